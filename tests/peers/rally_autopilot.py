#!/usr/bin/env python3
"""An ArduPilot-flavoured autopilot that keeps a rally list, built on pymavlink.

It answers the MAVLink mission protocol's download (MISSION_REQUEST_LIST,
MISSION_REQUEST_INT, the client's MISSION_ACK) with pymavlink's own
MISSION_COUNT and MISSION_ITEM_INT for mission_type RALLY, items
MAV_CMD_NAV_RALLY_POINT in MAV_FRAME_GLOBAL_RELATIVE_ALT as ArduPlane sends
them, and misbehaves on request:

  normal     the list, every request answered;
  lost-item  the first request for item 1 is never answered (a lost frame);
  error      every MISSION_REQUEST_INT is answered MISSION_ACK MAV_MISSION_ERROR;
  empty      the list is empty;
  changed    after the first download is acknowledged, the list changes
             (as a ground station uploading a new one in flight).

It streams just enough telemetry for masc to know where home is, and writes
every mission-protocol message it received, with times, as JSON.
"""
import argparse
import json
import os
import time

os.environ["MAVLINK20"] = "1"  # must be set before pymavlink is imported
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

# ArduPilot's SITL home (CMAC), altitude in mm AMSL.
HOME = (-353632610, 1491652300, 584000)
# (lat degE7, lon degE7, metres above home): what a ground station uploaded.
LIST_A = [
    (-353619091, 1491641298, 0),
    (-353794824, 1491806361, 3),
    (-353272049, 1491267395, -2),
]
LIST_B = [
    (-353619091, 1491641298, 0),
    (-353700000, 1491700000, 5),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True, help="masc's udpin port")
    ap.add_argument(
        "--behaviour", choices=["normal", "lost-item", "error", "empty", "changed"], required=True
    )
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{args.port}", source_system=1, source_component=1, dialect="ardupilotmega"
    )
    rally = [] if args.behaviour == "empty" else list(LIST_A)
    dropped_once = False
    received = []
    served = []
    boot = time.monotonic()
    next_hb = 0.0
    next_tel = 0.0
    t_end = boot + args.duration
    while time.monotonic() < t_end:
        now = time.monotonic() - boot
        t_ms = int(now * 1000) + 100_000
        if now >= next_hb:
            next_hb += 1.0
            conn.mav.heartbeat_send(
                mav.MAV_TYPE_FIXED_WING,
                mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                12,  # LOITER
                mav.MAV_STATE_ACTIVE,
            )
            conn.mav.home_position_send(HOME[0], HOME[1], HOME[2], 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
        if now >= next_tel:
            next_tel += 0.1
            conn.mav.global_position_int_send(
                t_ms, HOME[0] + 9000, HOME[1] - 11000, HOME[2] + 190000, 190000, 1200, -500, 0, 21000
            )
            conn.mav.attitude_send(t_ms, 0.3, -0.05, 2.1, 0, 0, 0)

        while True:
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "COMMAND_LONG":
                conn.mav.command_ack_send(msg.command, mav.MAV_RESULT_ACCEPTED)
                continue
            if not kind.startswith("MISSION_"):
                continue
            entry = {
                "t": now,
                "type": kind,
                "src": [msg.get_srcSystem(), msg.get_srcComponent()],
                "target": [msg.target_system, msg.target_component],
                "mission_type": msg.mission_type,
            }
            if kind == "MISSION_REQUEST_INT":
                entry["seq"] = msg.seq
            if kind == "MISSION_ACK":
                entry["result"] = msg.type
            received.append(entry)
            to = (msg.get_srcSystem(), msg.get_srcComponent())
            if msg.mission_type != mav.MAV_MISSION_TYPE_RALLY:
                continue
            if kind == "MISSION_REQUEST_LIST":
                conn.mav.mission_count_send(to[0], to[1], len(rally), mav.MAV_MISSION_TYPE_RALLY, 0)
            elif kind == "MISSION_REQUEST_INT":
                if args.behaviour == "error":
                    conn.mav.mission_ack_send(
                        to[0], to[1], mav.MAV_MISSION_ERROR, mav.MAV_MISSION_TYPE_RALLY, 0
                    )
                    continue
                if args.behaviour == "lost-item" and msg.seq == 1 and not dropped_once:
                    dropped_once = True
                    continue
                if msg.seq >= len(rally):
                    conn.mav.mission_ack_send(
                        to[0], to[1], mav.MAV_MISSION_INVALID_SEQUENCE, mav.MAV_MISSION_TYPE_RALLY, 0
                    )
                    continue
                lat, lon, alt = rally[msg.seq]
                conn.mav.mission_item_int_send(
                    to[0], to[1], msg.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    mav.MAV_CMD_NAV_RALLY_POINT, 0, 0, 0, 0, 0, 0, lat, lon, alt,
                    mav.MAV_MISSION_TYPE_RALLY,
                )
                served.append({"t": now, "seq": msg.seq})
            elif kind == "MISSION_ACK":
                if args.behaviour == "changed" and rally == LIST_A:
                    rally = list(LIST_B)
        time.sleep(0.002)

    with open(args.out, "w") as f:
        json.dump(
            {"home": HOME, "list_a": LIST_A, "list_b": LIST_B, "received": received, "served": served},
            f,
            indent=1,
        )


if __name__ == "__main__":
    main()
