#!/usr/bin/env python3
"""Engine-running and engine-failure time series from JSBSim's Cessna 172P,
for the engine monitor's tests (tests/data/jsbsim/*.csv).

Needs the `jsbsim` package from PyPI (it ships the engine and the c172p
model):  python3 -m venv .venv && .venv/bin/pip install jsbsim
then:    .venv/bin/python scripts/jsbsim_fixtures.py

Each case trims the aircraft in level cruise at 2000 m and 75 % throttle,
flies 10 s, then does its event and flies on with the controls fixed (no
autopilot: what the monitor sees before anyone reacts). Columns, 20 Hz, SI:
t_s, rpm, throttle_frac, accel_x_mps2 (body-x specific force at the pilot),
airspeed_mps (calibrated), height_agl_m, pitch_rad.
"""
import csv
import os
import sys

import jsbsim

FT = 0.3048
KT = 1852.0 / 3600.0
OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "data", "jsbsim")
EVENT_S = 10.0
DURATION_S = 40.0


def fly(name, event):
    fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    fdm.load_model("c172p")
    fdm["ic/h-sl-ft"] = 2000.0 / FT
    fdm["ic/vc-kts"] = 90.0
    fdm["ic/psi-true-deg"] = 0.0
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["fcs/mixture-cmd-norm"] = 1.0
    fdm["fcs/throttle-cmd-norm"] = 0.75
    fdm["propulsion/magneto_cmd"] = 3
    fdm.do_trim(1)
    dt = fdm.get_delta_t()
    every = max(1, int(round(0.05 / dt)))
    rows = []
    i = 0
    while fdm.get_sim_time() < DURATION_S:
        t = fdm.get_sim_time()
        event(fdm, t)
        if i % every == 0:
            rows.append([
                round(t, 3),
                round(fdm["propulsion/engine/engine-rpm"], 1),
                round(fdm["fcs/throttle-cmd-norm"], 3),
                round(fdm["accelerations/a-pilot-x-ft_sec2"] * FT, 4),
                round(fdm["velocities/vc-kts"] * KT, 3),
                round(fdm["position/h-agl-ft"] * FT, 2),
                round(fdm["attitude/theta-rad"], 5),
            ])
        fdm.run()
        i += 1
    path = os.path.join(OUT, name + ".csv")
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "rpm", "throttle_frac", "accel_x_mps2", "airspeed_mps", "height_agl_m", "pitch_rad"])
        w.writerows(rows)
    print(f"{path}: {len(rows)} rows", file=sys.stderr)


def nothing(fdm, t):
    pass


def mixture_cut(fdm, t):
    # Measured here (../shared/DESIGN.md): cutting the mixture stops the engine.
    if t >= EVENT_S:
        fdm["fcs/mixture-cmd-norm"] = 0.0


def throttle_chop(fdm, t):
    if t >= EVENT_S:
        fdm["fcs/throttle-cmd-norm"] = 0.0


def throttle_cut_then_full(fdm, t):
    # The engine fails and a pilot (or TECS) opens the throttle a second later.
    if t >= EVENT_S:
        fdm["fcs/mixture-cmd-norm"] = 0.0
    if t >= EVENT_S + 1.0:
        fdm["fcs/throttle-cmd-norm"] = 1.0


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    fly("c172-cruise", nothing)
    fly("c172-mixture-cut", mixture_cut)
    fly("c172-mixture-cut-full-throttle", throttle_cut_then_full)
    fly("c172-throttle-chop", throttle_chop)
