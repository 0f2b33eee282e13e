//! Property tests: whatever the state and the wind, guidance and control
//! give finite commands inside the envelope, and phases only move forward.

mod common;

use masc::control::PathFollower;
use masc::guidance::{Guidance, LandingGeometry, Runway};
use masc::model::{self, GliderState, ModelInput};
use masc::params::AircraftProfile;
use masc::planner::Setup;
use nalgebra::Vector2;
use proptest::prelude::*;

fn setup() -> Setup {
    let p = common::params();
    let profile = AircraftProfile::load(&p.aircraft_path()).unwrap();
    Setup::engine_out(&p, &profile, 0.0)
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -1.0e5..1.0e5f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
    ]
}

prop_compose! {
    fn state()(n in -60_000.0..60_000.0f64, e in -60_000.0..60_000.0f64, h in -100.0..6000.0f64,
               heading in -10.0..10.0f64, bank in -1.5..1.5f64, v in 0.0..120.0f64,
               vn in -80.0..80.0f64, ve in -80.0..80.0f64) -> GliderState {
        GliderState { t_s: 0.0, north_m: n, east_m: e, height_m: h, heading_rad: heading, bank_rad: bank,
                      airspeed_mps: v, climb_mps: 0.0, vel_ne_mps: [vn, ve] }
    }
}

prop_compose! {
    fn runway()(n in -20_000.0..20_000.0f64, e in -20_000.0..20_000.0f64, h in 0.0..1500.0f64,
                heading in 0.0..6.3f64, len in 100.0..3000.0f64) -> Runway {
        Runway { threshold_ne_m: Vector2::new(n, e), height_m: h, heading_rad: heading, length_m: len, width_m: 30.0 }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn commands_are_finite_and_inside_the_envelope(s in state(), rw in runway(), wn in -30.0..30.0f64, we in -30.0..30.0f64,
                                                  junk_n in any_f64(), junk_h in any_f64()) {
        let setup = setup();
        let geo = LandingGeometry::new(rw, &s, [wn, we], &setup.glider, &setup.guidance);
        let mut g = Guidance::new(geo, &s, setup.guidance);
        let mut f = PathFollower::new(setup.control);
        // The state as given, and the same with one field corrupted.
        let mut bad = s;
        bad.north_m = junk_n;
        bad.height_m = junk_h;
        for st in [s, bad] {
            let out = g.update(&st, [wn, we], &setup.glider);
            prop_assert!(out.course_sp_rad.is_finite() && out.airspeed_sp_mps.is_finite() && out.bank_ff_rad.is_finite());
            prop_assert!(out.airspeed_sp_mps >= setup.glider.min_airspeed_mps - 1e-9);
            let t = f.update(&out, st.course_rad(), st.airspeed_mps, st.climb_mps, 0.05);
            prop_assert!(t.roll_sp_rad.is_finite() && t.pitch_sp_rad.is_finite());
            prop_assert!(t.roll_sp_rad.abs() <= setup.control.bank_max_rad + 1e-12);
            prop_assert!(t.pitch_sp_rad >= setup.control.pitch_min_rad - 1e-12);
            prop_assert!(t.pitch_sp_rad <= setup.control.pitch_max_rad + 1e-12);
        }
    }

    #[test]
    fn phases_never_go_backwards_in_a_closed_loop(s in state(), rw in runway(), wn in -15.0..15.0f64, we in -15.0..15.0f64) {
        let setup = setup();
        let mut s = s;
        s.height_m = s.height_m.max(rw.height_m + 50.0);
        s.airspeed_mps = s.airspeed_mps.max(30.0);
        let geo = LandingGeometry::new(rw, &s, [wn, we], &setup.glider, &setup.guidance);
        let mut g = Guidance::new(geo, &s, setup.guidance);
        let mut f = PathFollower::new(setup.control);
        let mut last = g.phase();
        for _ in 0..3000 {
            let out = g.update(&s, [wn, we], &setup.glider);
            prop_assert!(out.phase >= last, "{:?} after {:?}", out.phase, last);
            last = out.phase;
            let t = f.update(&out, s.course_rad(), s.airspeed_mps, s.climb_mps, 0.2);
            let u = ModelInput { bank_sp_rad: t.roll_sp_rad, airspeed_sp_mps: t.airspeed_sp_mps, flare_climb_mps: None };
            model::step(&setup.glider, &mut s, &u, [wn, we], 0.0, 0.2);
            prop_assert!(s.north_m.is_finite() && s.height_m.is_finite() && s.heading_rad.is_finite());
            if s.height_m <= rw.height_m { break; }
        }
    }
}
