#!/usr/bin/env python3
"""A pymavlink autopilot that signs its frames with a shared MAVLink 2 key
and verifies masc's; plus two intruders on the same port claiming the
autopilot's ids: one unsigned, one signed with another key. Writes what
pymavlink's signing counted, as JSON, to --out."""
import argparse
import json
import os
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--key-hex", required=True)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    key = bytes.fromhex(a.key_hex)
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{a.port}", source_system=1, source_component=1,
                                      dialect="ardupilotmega")
    conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
    unsigned = mavutil.mavlink_connection(f"udpout:127.0.0.1:{a.port}", source_system=1, source_component=1,
                                          dialect="ardupilotmega")
    forged = mavutil.mavlink_connection(f"udpout:127.0.0.1:{a.port}", source_system=1, source_component=1,
                                        dialect="ardupilotmega")
    forged.setup_signing(bytes(32), sign_outgoing=True, allow_unsigned_callback=None)
    base = mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    received = {}
    start = time.monotonic()
    next_hb = 0.0
    while time.monotonic() - start < a.duration:
        now = time.monotonic() - start
        if now >= next_hb:
            next_hb += 0.5
            conn.mav.heartbeat_send(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 12,
                                    mav.MAV_STATE_ACTIVE)
            # Intruders: the autopilot's ids, a mode nobody asked for.
            unsigned.mav.heartbeat_send(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 5,
                                        mav.MAV_STATE_ACTIVE)
            forged.mav.heartbeat_send(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 0,
                                      mav.MAV_STATE_ACTIVE)
        while True:
            m = conn.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                k = f"{m.get_srcSystem()}/{m.get_srcComponent()}/{m.get_type()}"
                received[k] = received.get(k, 0) + 1
        time.sleep(0.005)
    s = conn.mav.signing
    with open(a.out, "w") as f:
        json.dump({"received": received, "goodsig": s.goodsig_count, "badsig": s.badsig_count,
                   "unsigned": s.unsigned_count, "reject": s.reject_count}, f)


if __name__ == "__main__":
    main()
