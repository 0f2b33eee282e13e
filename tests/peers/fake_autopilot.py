#!/usr/bin/env python3
"""A stand-in autopilot for masc's integration tests, built on pymavlink.

It streams constant, known telemetry over UDP to a masc listening with
udpin, answers SET_MESSAGE_INTERVAL the way the real autopilot does
(../shared/autopilots/), records everything masc sends, and writes what it
sent and what it received as JSON. A second vehicle (system 2) can be added
to check that masc ignores it.
"""
import argparse
import json
import math
import os
import time

os.environ["MAVLINK20"] = "1"  # must be set before pymavlink is imported
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

# What we fly: a loiter near ArduPilot's SITL home (CMAC), constant values.
HOME = (-353632610, 1491652300, 584000)
SENT = {
    "lat_e7": -353632610 + 8993,
    "lon_e7": 1491652300 - 11000,
    "alt_mm": 774000,
    "relative_alt_mm": 190000,
    "vx_cms": 1234,
    "vy_cms": -567,
    "vz_cms": 89,
    "roll_rad": 0.4363,
    "pitch_rad": -0.0523,
    "yaw_rad": 2.1,
    "airspeed_mps": 21.5,
    "groundspeed_mps": 23.25,
    "climb_mps": -0.75,
    "throttle_pct": 48,
    "wind_from_deg": 250.0,
    "wind_speed_mps": 6.5,
    "rpm": 3283.0,
    "xacc_mg": -59,
    "highres_xacc_mps2": -0.58,
    "servo3_us": 1480,
}
FOREIGN = {"lat_e7": 476000000, "lon_e7": 85000000}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--flavour", choices=["ardupilot", "px4"], required=True)
    ap.add_argument("--port", type=int, required=True, help="masc's udpin port")
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--foreign", action="store_true", help="also play a second vehicle, system 2")
    args = ap.parse_args()

    px4 = args.flavour == "px4"
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{args.port}", source_system=1, source_component=1, dialect="ardupilotmega"
    )
    other = None
    if args.foreign:
        other = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{args.port}", source_system=2, source_component=1, dialect="ardupilotmega"
        )
    autopilot = mav.MAV_AUTOPILOT_PX4 if px4 else mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    # ArduPlane LOITER is 12; PX4 AUTO.LOITER is main 4, sub 3.
    custom_mode = (4 << 16) | (3 << 24) if px4 else 12
    base_mode = mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    received = {"heartbeats": [], "interval_requests": [], "other": []}
    boot = time.monotonic()
    next_hb = 0.0
    next_tel = 0.0
    t_end = boot + args.duration
    while time.monotonic() < t_end:
        now = time.monotonic() - boot
        t_ms = int(now * 1000) + 100_000
        if now >= next_hb:
            next_hb += 1.0
            conn.mav.heartbeat_send(mav.MAV_TYPE_FIXED_WING, autopilot, base_mode, custom_mode, mav.MAV_STATE_ACTIVE)
            if other:
                other.mav.heartbeat_send(
                    mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_PX4, base_mode, 0, mav.MAV_STATE_ACTIVE
                )
        if now >= next_tel:
            next_tel += 0.05  # 20 Hz
            s = SENT
            conn.mav.global_position_int_send(
                t_ms, s["lat_e7"], s["lon_e7"], s["alt_mm"], s["relative_alt_mm"],
                s["vx_cms"], s["vy_cms"], s["vz_cms"], 21000,
            )
            conn.mav.attitude_send(t_ms, s["roll_rad"], s["pitch_rad"], s["yaw_rad"], 0.01, -0.02, 0.03)
            conn.mav.vfr_hud_send(
                s["airspeed_mps"], s["groundspeed_mps"], int(math.degrees(s["yaw_rad"])),
                s["throttle_pct"], 774.0, s["climb_mps"],
            )
            conn.mav.home_position_send(HOME[0], HOME[1], HOME[2], 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
            conn.mav.extended_sys_state_send(0, mav.MAV_LANDED_STATE_IN_AIR)
            conn.mav.servo_output_raw_send(
                t_ms * 1000 & 0xFFFFFFFF, 0, 1500, 1500, s["servo3_us"] if not px4 else 1500, 1500, 0, 0, 0, 0
            )
            if px4:
                conn.mav.highres_imu_send(
                    t_ms * 1000, s["highres_xacc_mps2"], 0.1, -9.8, 0, 0, 0, 0, 0, 0, 1013, 0, 190, 20, 0x1FFF
                )
            else:
                conn.mav.raw_imu_send(t_ms * 1000, s["xacc_mg"], 10, -1000, 0, 0, 0, 0, 0, 0)
                conn.mav.rpm_send(s["rpm"], -1.0)
                conn.mav.wind_send(s["wind_from_deg"], s["wind_speed_mps"], 0.0)
            if other:
                other.mav.global_position_int_send(t_ms, FOREIGN["lat_e7"], FOREIGN["lon_e7"], 500000, 0, 0, 0, 0, 0)
                other.mav.attitude_send(t_ms, -1.0, 0.5, -2.0, 0, 0, 0)

        while True:
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            kind = msg.get_type()
            src = [msg.get_srcSystem(), msg.get_srcComponent()]
            v2 = msg.get_header().mlen is not None and conn.mavlink20()
            if kind == "HEARTBEAT":
                received["heartbeats"].append(
                    {"src": src, "type": msg.type, "autopilot": msg.autopilot, "v2": v2, "t": now}
                )
            elif kind == "COMMAND_LONG" and msg.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                msg_id = int(msg.param1)
                received["interval_requests"].append(
                    {
                        "src": src,
                        "target": [msg.target_system, msg.target_component],
                        "msg_id": msg_id,
                        "interval_us": msg.param2,
                        "t": now,
                    }
                )
                # PX4 refuses RAW_IMU; everything else is accepted (RAW_RPM
                # then never arrives, as in SIH).
                refused = px4 and msg_id == mav.MAVLINK_MSG_ID_RAW_IMU
                result = mav.MAV_RESULT_DENIED if refused else mav.MAV_RESULT_ACCEPTED
                conn.mav.command_ack_send(mav.MAV_CMD_SET_MESSAGE_INTERVAL, result)
            elif kind != "BAD_DATA":
                received["other"].append(kind)
        time.sleep(0.002)

    with open(args.out, "w") as f:
        json.dump({"sent": SENT, "home": HOME, "foreign": FOREIGN, "received": received}, f, indent=1)


if __name__ == "__main__":
    main()
