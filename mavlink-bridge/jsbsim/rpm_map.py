#!/usr/bin/env python3
"""Measures JSBSim c172p's engine RPM against throttle, height and airspeed,
engine healthy, wings level, the airspeed held by the elevator (so the
aircraft climbs or descends as the throttle dictates), the mixture leaned
with height exactly as helper.py leans it. Prints one CSV row per settled
point: throttle, h_sl_m, vc_mps (calibrated), rho_kgm3, rpm, ax_mps2.

  .venv/bin/python mavlink-bridge/jsbsim/rpm_map.py > rpm_map.csv

The fit in params/aircraft/cessna172.toml ([engine] rpm_*) comes from it.
"""
import os
import sys

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

FT = 0.3048
KT = 1852.0 / 3600.0
SLUG_FT3 = 515.378818


def settle(h_sl_m, vc_mps, throttle, seconds=40.0):
    fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    fdm.set_dt(1.0 / 120.0)
    fdm.load_model("c172p")
    fdm["ic/lat-geod-deg"] = 40.7
    fdm["ic/long-gc-deg"] = -74.0
    fdm["ic/h-sl-ft"] = h_sl_m / FT
    fdm["ic/terrain-elevation-ft"] = 0.0
    fdm["ic/psi-true-deg"] = 0.0
    fdm["ic/vc-kts"] = vc_mps / KT
    fdm["ic/gamma-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    mixture = max(0.6, min(1.0, 1.0 - 0.2 * h_sl_m / 3000.0))
    fdm["fcs/mixture-cmd-norm"] = mixture
    fdm["propulsion/magneto_cmd"] = 3
    fdm["fcs/throttle-cmd-norm"] = 0.75
    try:
        fdm.do_trim(1)
    except Exception:
        pass
    fdm["fcs/throttle-cmd-norm"] = throttle
    integ = 0.0
    theta_sp = fdm["attitude/theta-rad"]
    dt = fdm.get_delta_t()
    samples = []
    n = int(seconds / dt)
    for i in range(n):
        vc = fdm["velocities/vc-kts"] * KT
        # Airspeed by pitch: nose up when fast.
        theta_sp += 0.02 * (vc - vc_mps) * dt
        theta_sp = max(-0.4, min(0.35, theta_sp))
        e = theta_sp + 0.01 * (vc - vc_mps) - fdm["attitude/theta-rad"]
        integ = max(-0.3, min(0.3, integ + e * dt))
        elev = -(3.0 * e + 1.0 * integ - 1.2 * fdm["velocities/q-rad_sec"])
        fdm["fcs/elevator-cmd-norm"] = max(-1.0, min(1.0, elev))
        ail = 2.0 * (0.0 - fdm["attitude/phi-rad"]) - 0.5 * fdm["velocities/p-rad_sec"]
        fdm["fcs/aileron-cmd-norm"] = max(-1.0, min(1.0, ail))
        fdm.run()
        if i * dt > seconds - 10.0:
            samples.append((
                fdm["propulsion/engine/engine-rpm"],
                fdm["velocities/vc-kts"] * KT,
                fdm["atmosphere/rho-slugs_ft3"] * SLUG_FT3,
                fdm["accelerations/a-pilot-x-ft_sec2"] * FT,
                fdm["position/h-sl-ft"] * FT,
                fdm["velocities/vtrue-kts"] * KT,
            ))
    k = len(samples)
    return [sum(s[j] for s in samples) / k for j in range(6)]


def main():
    print("throttle,h_sl_m,vc_mps,vt_mps,rho_kgm3,rpm,ax_mps2")
    for h in [300.0, 1500.0, 2500.0, 3800.0]:
        for vc in [30.0, 35.0, 40.0, 46.0, 52.0, 58.0]:
            for th in [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.75, 0.9, 1.0]:
                rpm, v, rho, ax, hh, vt = settle(h, vc, th)
                print(f"{th:.2f},{hh:.0f},{v:.2f},{vt:.2f},{rho:.4f},{rpm:.1f},{ax:.3f}")
                sys.stdout.flush()


if __name__ == "__main__":
    main()
