#!/usr/bin/env python3
"""mavlink-bridge's JSBSim helper: drives JSBSim through its Python module
(the `jsbsim` package from PyPI ships the engine and the c172p model) on a
line protocol over stdin/stdout, so the bridge can lock-step it as fast as
the CPU allows. SI units on the wire; JSBSim's own units stay in here.

  init <json>   {"model","dt_s","lat_deg","lon_deg","h_sl_m","psi_deg","vc_mps",
                 "terrain_sl_m","throttle","wind_ned_mps":[n,e,d],
                 "turbulence": null | {"severity","w20_mps","seed"}}
                -> "ok <dt_s> <throttle> <mixture> <pitch trim> <theta_rad>" after
                   trimming level flight with the engine running
  step <n> <aileron> <elevator> <rudder> <throttle> <mixture> <wn> <we> <wd>
                -> state: t lat lon h_sl vn ve vd phi theta psi p q r vc vt rpm ax wow
                   h_agl beta turb_n turb_e turb_d
  quit

Controls are JSBSim's normalised commands (-1..1, throttle and mixture
0..1); the pitch trim found by the trim stays applied. Wind is the air
mass's velocity NED, m/s (where it blows to), without turbulence: that is
JSBSim's Milspec model, seeded, when "turbulence" is given.
"""
import json
import os
import sys

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

FT = 0.3048
KT = 1852.0 / 3600.0


def main():
    fdm = None
    out = sys.stdout
    for line in sys.stdin:
        parts = line.split(None, 1)
        if not parts:
            continue
        cmd = parts[0]
        if cmd == "quit":
            break
        if cmd == "init":
            a = json.loads(parts[1])
            fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
            fdm.set_debug_level(0)
            # The bridge steps a whole number of iterations: the helper's dt
            # must divide its step exactly or the two clocks drift apart.
            fdm.set_dt(a.get("dt_s", 0.01))
            if not fdm.load_model(a.get("model", "c172p")):
                out.write("error cannot load model\n")
                out.flush()
                continue
            fdm["ic/lat-geod-deg"] = a["lat_deg"]
            fdm["ic/long-gc-deg"] = a["lon_deg"]
            fdm["ic/h-sl-ft"] = a["h_sl_m"] / FT
            fdm["ic/terrain-elevation-ft"] = a["terrain_sl_m"] / FT
            fdm["ic/psi-true-deg"] = a["psi_deg"]
            fdm["ic/vc-kts"] = a["vc_mps"] / KT
            fdm["ic/gamma-deg"] = 0.0
            wn, we, wd = a.get("wind_ned_mps", [0.0, 0.0, 0.0])
            fdm["atmosphere/wind-north-fps"] = wn / FT
            fdm["atmosphere/wind-east-fps"] = we / FT
            fdm["atmosphere/wind-down-fps"] = wd / FT
            turb = a.get("turbulence")
            if turb:
                # Before run_ic: the seed feeds the generator it creates.
                fdm["simulation/randomseed"] = turb["seed"] % 2147483647
            fdm.run_ic()
            if turb:
                fdm["atmosphere/turb-type"] = 3  # ttMilspec
                fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = turb["w20_mps"] / FT
                fdm["atmosphere/turbulence/milspec/severity"] = turb["severity"]
            fdm["propulsion/set-running"] = -1
            # Full rich floods the engine high up: lean with height, as a pilot
            # would (0.8 at 3000 m keeps the c172p running at full power).
            mixture = max(0.6, min(1.0, 1.0 - 0.2 * a["h_sl_m"] / 3000.0))
            fdm["fcs/mixture-cmd-norm"] = mixture
            fdm["propulsion/magneto_cmd"] = 3
            fdm["fcs/throttle-cmd-norm"] = a.get("throttle", 0.75)
            try:
                fdm.do_trim(1)
            except Exception as e:  # a failed trim still leaves a flyable state
                sys.stderr.write(f"trim: {e}\n")
            out.write(f"ok {fdm.get_delta_t()} {fdm['fcs/throttle-cmd-norm']} {mixture} "
                      f"{fdm['fcs/pitch-trim-cmd-norm']} {fdm['attitude/theta-rad']}\n")
            out.flush()
            continue
        if cmd == "step" and fdm is not None:
            v = parts[1].split()
            n = int(v[0])
            ail, elev, rud, thr, mix, wn, we, wd = (float(x) for x in v[1:9])
            fdm["fcs/aileron-cmd-norm"] = ail
            fdm["fcs/elevator-cmd-norm"] = elev
            fdm["fcs/rudder-cmd-norm"] = rud
            fdm["fcs/throttle-cmd-norm"] = thr
            fdm["fcs/mixture-cmd-norm"] = mix
            fdm["atmosphere/wind-north-fps"] = wn / FT
            fdm["atmosphere/wind-east-fps"] = we / FT
            fdm["atmosphere/wind-down-fps"] = wd / FT
            for _ in range(n):
                fdm.run()
            s = (
                fdm.get_sim_time(),
                fdm["position/lat-geod-deg"],
                fdm["position/long-gc-deg"],
                fdm["position/h-sl-ft"] * FT,
                fdm["velocities/v-north-fps"] * FT,
                fdm["velocities/v-east-fps"] * FT,
                fdm["velocities/v-down-fps"] * FT,
                fdm["attitude/phi-rad"],
                fdm["attitude/theta-rad"],
                fdm["attitude/psi-rad"],
                fdm["velocities/p-rad_sec"],
                fdm["velocities/q-rad_sec"],
                fdm["velocities/r-rad_sec"],
                fdm["velocities/vc-kts"] * KT,
                fdm["velocities/vtrue-kts"] * KT,
                fdm["propulsion/engine/engine-rpm"],
                fdm["accelerations/a-pilot-x-ft_sec2"] * FT,
                max(fdm["gear/unit[0]/WOW"], fdm["gear/unit[1]/WOW"], fdm["gear/unit[2]/WOW"]),
                fdm["position/h-agl-ft"] * FT,
                fdm["aero/beta-rad"],
                fdm["atmosphere/turb-north-fps"] * FT,
                fdm["atmosphere/turb-east-fps"] * FT,
                fdm["atmosphere/turb-down-fps"] * FT,
            )
            out.write(" ".join(f"{x:.9g}" for x in s) + "\n")
            out.flush()
            continue
        out.write(f"error unknown command {cmd}\n")
        out.flush()


if __name__ == "__main__":
    main()
