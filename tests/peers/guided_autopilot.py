#!/usr/bin/env python3
"""A pymavlink stand-in for ArduPlane or PX4 in guided/offboard control, for
masc's executive tests. It reproduces the documented behaviour that the
daemon depends on (../shared/autopilots/):

ArduPlane: GUIDED is custom_mode 15; MAV_CMD_DO_SET_MODE is ACKed (SET_MODE
is not); SET_ATTITUDE_TARGET is ignored outside GUIDED; the type_mask is
inverted (bit 7 clear forces roll, pitch and yaw-as-rudder); forced values
lapse after 3 s; GUIDED_CHANGE_HEADING answers FAILED outside GUIDED;
intervals above 40 Hz are DENIED.

PX4: OFFBOARD is main mode 6 (custom_mode 6 << 16); the switch is
TEMPORARILY_REJECTED unless setpoints have streamed for 1 s; OFFBOARD is left
for POSCTL 1.5 s after the last setpoint.

It flies a crude kinematic aircraft: level cruise until --fail-at, then a
glide whose turn rate follows the forced roll. The engine failure looks as
measured: RPM to 0 with a 0.14 s time constant, throttle to 100 %, body-x
specific force to about -0.6 g (ArduPlane) or -5 m/s^2 (PX4 SIH).
Everything received is written as JSON to --out.
"""
import argparse
import json
import math
import os
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

G = 9.80665
ARDU_GUIDED, ARDU_AUTO = 15, 10
PX4_OFFBOARD = 6 << 16
PX4_POSCTL = 3 << 16
PX4_MISSION = (4 << 16) | (4 << 24)


def euler(q):
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--flavour", choices=["ardupilot", "px4"], required=True)
    ap.add_argument("--port", type=int, required=True, help="masc's udpin port")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--fail-at", type=float, default=4.0)
    ap.add_argument("--pilot-at", type=float, default=None, help="a pilot changes mode at this time")
    ap.add_argument("--silence", default=None, help="FROM:TO, send nothing in between (link loss)")
    ap.add_argument("--refuse", type=int, default=0, help="refuse the guided mode this many times")
    ap.add_argument("--home", required=True, help="lat,lon,alt of home")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    px4 = args.flavour == "px4"
    lat0, lon0, alt0 = (float(x) for x in args.home.split(","))
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{args.port}", source_system=1, source_component=1, dialect="ardupilotmega"
    )
    autopilot = mav.MAV_AUTOPILOT_PX4 if px4 else mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    mode = PX4_MISSION if px4 else ARDU_AUTO
    base_mode = mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    silence = tuple(float(x) for x in args.silence.split(":")) if args.silence else None
    refusals_left = args.refuse

    # The aircraft: 300 m south-west of home, 190 m up, flying north-east.
    north, east, height = -300.0, -300.0, 190.0
    heading = math.radians(45.0)
    airspeed = 11.0 if px4 else 22.0
    roll = pitch = 0.0
    rpm = 0.0 if px4 else 3408.0

    forced_roll = forced_pitch = None  # (value, t)
    last_setpoint_t = None
    stream_since = None
    rec = {
        "targets": [], "mode_commands": [], "set_mode": [], "heading_commands": [],
        "intervals": [], "heartbeats_sent": [], "lapses": [], "mode_log": [],
    }

    def set_mode(m, now, why):
        nonlocal mode, forced_roll, forced_pitch
        if m != mode:
            mode = m
            forced_roll = forced_pitch = None
            rec["mode_log"].append({"t": now, "mode": m, "why": why})

    def guided():
        return mode == (PX4_OFFBOARD if px4 else ARDU_GUIDED)

    boot = time.monotonic()
    next_hb = next_tel = 0.0
    last_step = 0.0
    pilot_done = False
    while True:
        now = time.monotonic() - boot
        if now > args.duration:
            break
        dt = now - last_step
        last_step = now
        failed = now >= args.fail_at
        quiet = silence is not None and silence[0] <= now < silence[1]

        if args.pilot_at is not None and not pilot_done and now >= args.pilot_at:
            pilot_done = True
            set_mode(PX4_POSCTL if px4 else 5, now, "pilot")  # FBWA on ArduPlane

        # ArduPlane: forced values lapse after 3 s; PX4: OFFBOARD lost after 1.5 s.
        if not px4 and guided() and (forced_roll or forced_pitch):
            last = max(x[1] for x in (forced_roll, forced_pitch) if x)
            if now - last >= 3.0:
                rec["lapses"].append(now)
                forced_roll = forced_pitch = None
        if px4 and guided() and (last_setpoint_t is None or now - last_setpoint_t > 1.5):
            set_mode(PX4_POSCTL, now, "offboard lost")

        # Kinematics.
        if not failed:
            throttle, roll_sp, pitch_sp = (0.66 if px4 else 0.48), 0.0, 0.0
            climb = 0.0
        else:
            throttle = 1.0
            roll_sp = forced_roll[0] if (guided() and forced_roll) else 0.0
            pitch_sp = forced_pitch[0] if (guided() and forced_pitch) else -0.05
            airspeed += (8.0 - airspeed) * min(1.0, dt / 2.0) if not px4 else (6.0 - airspeed) * min(1.0, dt)
            climb = -1.2 if not px4 else -3.2
        rpm = rpm * math.exp(-dt / 0.14) if failed else rpm
        if rpm < 1:
            rpm = 0.0
        roll += (roll_sp - roll) * min(1.0, dt / 0.4)
        pitch += (pitch_sp - pitch) * min(1.0, dt / 0.3)
        heading += G * math.tan(roll) / max(airspeed, 1.0) * dt
        north += airspeed * math.cos(heading) * dt
        east += airspeed * math.sin(heading) * dt
        height += climb * dt
        xacc = (-5.0 if px4 else -5.9) if failed and now - args.fail_at < 6.0 else (-0.96 if px4 else -0.58)
        if failed and now - args.fail_at >= 6.0:
            xacc = (-4.5 if px4 else G * math.sin(pitch))

        t_ms = int(now * 1000) + 100_000
        if not quiet and now >= next_hb:
            next_hb += 1.0
            conn.mav.heartbeat_send(mav.MAV_TYPE_FIXED_WING, autopilot, base_mode, mode, mav.MAV_STATE_ACTIVE)
            rec["heartbeats_sent"].append({"t": now, "mode": mode})
        if not quiet and now >= next_tel:
            next_tel += 0.05  # 20 Hz
            lat = lat0 + math.degrees(north / 6378137.0)
            lon = lon0 + math.degrees(east / (6378137.0 * math.cos(math.radians(lat0))))
            vn, ve = airspeed * math.cos(heading), airspeed * math.sin(heading)
            hdg = int(math.degrees(heading) % 360 * 100)
            conn.mav.attitude_send(t_ms, roll, pitch, math.atan2(math.sin(heading), math.cos(heading)), 0, 0, 0)
            conn.mav.global_position_int_send(
                t_ms, int(lat * 1e7), int(lon * 1e7), int((alt0 + height) * 1000), int(height * 1000),
                int(vn * 100), int(ve * 100), int(-climb * 100), hdg,
            )
            conn.mav.vfr_hud_send(airspeed, airspeed, int(math.degrees(heading) % 360), int(throttle * 100),
                                  alt0 + height, climb)
            conn.mav.home_position_send(int(lat0 * 1e7), int(lon0 * 1e7), int(alt0 * 1000), 0, 0, 0,
                                        [1, 0, 0, 0], 0, 0, 0)
            pwm = int(1000 + 1000 * throttle)
            if px4:
                conn.mav.servo_output_raw_send(t_ms * 1000 & 0xFFFFFFFF, 0, 1500, 1500, 1500, pwm, 0, 0, 0, 0)
                conn.mav.highres_imu_send(t_ms * 1000, xacc, 0.0, -9.8, 0, 0, 0, 0, 0, 0, 1013, 0, 190, 20, 0x1FFF)
            else:
                conn.mav.servo_output_raw_send(t_ms * 1000 & 0xFFFFFFFF, 0, 1500, 1500, pwm, 1500, 0, 0, 0, 0)
                conn.mav.raw_imu_send(t_ms * 1000, int(xacc / G * 1000), 0, -1000, 0, 0, 0, 0, 0, 0)
                conn.mav.rpm_send(rpm, -1.0)
                conn.mav.wind_send(0.0, 0.0, 0.0)

        while True:
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "SET_ATTITUDE_TARGET":
                r, p, y = euler(msg.q)
                entry = {"t": now, "mode": mode, "mask": msg.type_mask, "roll": r, "pitch": p, "yaw": y,
                         "thrust": msg.thrust, "target": [msg.target_system, msg.target_component],
                         "applied": guided(), "quiet": quiet}
                rec["targets"].append(entry)
                if px4:
                    if last_setpoint_t is None or now - last_setpoint_t > 0.5:
                        stream_since = now
                    last_setpoint_t = now
                if guided():
                    mask = msg.type_mask
                    att_ignored = mask & 128
                    if px4:
                        forced_roll, forced_pitch = (r, now), (p, now)
                    else:
                        if not att_ignored or not mask & 1:
                            forced_roll = (r, now)
                        if not att_ignored or not mask & 2:
                            forced_pitch = (p, now)
            elif kind in ("COMMAND_LONG", "COMMAND_INT"):
                cmd = msg.command
                if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                    rec["intervals"].append({"t": now, "msg_id": int(msg.param1), "interval_us": msg.param2})
                    too_fast = (not px4) and 0 < msg.param2 < 25000
                    denied = too_fast or (px4 and int(msg.param1) == mav.MAVLINK_MSG_ID_RAW_IMU)
                    conn.mav.command_ack_send(cmd, mav.MAV_RESULT_DENIED if denied else mav.MAV_RESULT_ACCEPTED)
                elif cmd == mav.MAV_CMD_DO_SET_MODE:
                    want = (int(msg.param2) << 16 | int(msg.param3) << 24) if px4 else int(msg.param2)
                    rec["mode_commands"].append({"t": now, "want": want, "kind": kind})
                    is_guided = want == (PX4_OFFBOARD if px4 else ARDU_GUIDED)
                    if is_guided and refusals_left > 0:
                        refusals_left -= 1
                        conn.mav.command_ack_send(cmd, mav.MAV_RESULT_DENIED)
                    elif px4 and is_guided and not (stream_since is not None and now - stream_since >= 1.0
                                                    and last_setpoint_t is not None and now - last_setpoint_t < 0.5):
                        conn.mav.command_ack_send(cmd, mav.MAV_RESULT_TEMPORARILY_REJECTED)
                    else:
                        conn.mav.command_ack_send(cmd, mav.MAV_RESULT_ACCEPTED)
                        set_mode(want, now, "command")
                elif cmd == mav.MAV_CMD_GUIDED_CHANGE_HEADING:
                    rec["heading_commands"].append({"t": now, "frame_param1": msg.param1, "deg": msg.param2,
                                                    "lat_accel": msg.param3, "kind": kind, "mode": mode})
                    ok = (not px4) and guided()
                    conn.mav.command_ack_send(cmd, mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED)
                else:
                    conn.mav.command_ack_send(cmd, mav.MAV_RESULT_UNSUPPORTED)
            elif kind == "SET_MODE":
                rec["set_mode"].append({"t": now, "custom_mode": msg.custom_mode})
                set_mode(msg.custom_mode, now, "SET_MODE")  # no ACK, as ArduPlane
        time.sleep(0.002)

    with open(args.out, "w") as f:
        json.dump(rec, f, indent=1)


if __name__ == "__main__":
    main()
