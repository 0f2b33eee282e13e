//! Guidance laws and the phase machine, given / when / then.

use super::*;
use crate::params::AircraftProfile;

fn glider() -> GliderParams {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/aircraft/cessna172.toml");
    let profile = AircraftProfile::load(&path).expect("profile");
    GliderParams::engine_out(&profile, 30f64.to_radians(), 0.0)
}

fn cfg() -> GuidanceConfig {
    GuidanceConfig {
        lookahead_m: 250.0,
        loiter_lead_rad: 30f64.to_radians(),
        hysteresis_m: 10.0,
        final_length_turn_radii: 5.0,
        touchdown_frac: 0.25,
        final_slope_margin_frac: 0.0,
        s_turn_max_rad: 0.0,
        s_turn_wide_max_rad: 0.0,
    }
}

/// A northbound runway at the origin, 1200 m × 30 m, 100 m up.
fn runway() -> Runway {
    Runway {
        threshold_ne_m: Vector2::new(0.0, 0.0),
        height_m: 100.0,
        heading_rad: 0.0,
        length_m: 1200.0,
        width_m: 30.0,
    }
}

fn at(n: f64, e: f64, h: f64, heading_rad: f64) -> GliderState {
    GliderState {
        t_s: 0.0,
        north_m: n,
        east_m: e,
        height_m: h,
        heading_rad,
        bank_rad: 0.0,
        airspeed_mps: 35.0,
        climb_mps: 0.0,
        vel_ne_mps: [35.0 * heading_rad.cos(), 35.0 * heading_rad.sin()],
    }
}

#[test]
fn cutoff_height_is_higher_in_a_headwind_and_lower_in_a_tailwind() {
    // Given the same runway and aircraft, when the wind on the final changes,
    // then z_a follows the ground speed along the final.
    let g = glider();
    let from = at(-10_000.0, 3000.0, 2000.0, 0.0);
    let calm = LandingGeometry::new(runway(), &from, [0.0, 0.0], &g, &cfg());
    let head = LandingGeometry::new(runway(), &from, [-10.0, 0.0], &g, &cfg());
    let tail = LandingGeometry::new(runway(), &from, [10.0, 0.0], &g, &cfg());
    // The same wind speed gives the same circle either way, so the whole
    // difference is the final's: L₀ (k_head − k_tail).
    assert_eq!(head.loiter_radius_m, tail.loiter_radius_m);
    let diff = head.cutoff_height_m - tail.cutoff_height_m;
    let expected_diff = head.final_length_m * (head.final_slope - tail.final_slope);
    assert!(diff > 50.0, "headwind needs more height: {diff}");
    assert!((diff - expected_diff).abs() < 1e-9);
    // In calm air: the final and the half turn, from the polar.
    let expected_calm = 100.0
        + g.ground_clearance_m
        + calm.final_length_m * calm.final_slope
        + std::f64::consts::PI * calm.loiter_radius_m * calm.loiter_slope;
    assert!((calm.cutoff_height_m - expected_calm).abs() < 1e-9);
    // The final's slope is sink over ground speed: in still air the polar's 1/(L/D).
    let v_tas = g.tas(g.best_glide_mps, 100.0);
    let expected = g.sink_tas_mps(g.best_glide_mps, 0.0, 100.0) / v_tas;
    assert!((calm.final_slope - expected).abs() < 1e-12);
    let expected_head = g.sink_tas_mps(g.best_glide_mps, 0.0, 100.0) / (v_tas - 10.0);
    assert!((head.final_slope - expected_head).abs() < 1e-12);
}

#[test]
fn the_circle_is_tangent_to_the_final_on_the_aircraft_side() {
    let g = glider();
    // From the east (right of a northbound final): clockwise circle on the right.
    let east = LandingGeometry::new(
        runway(),
        &at(-5000.0, 4000.0, 1500.0, 0.0),
        [0.0, 0.0],
        &g,
        &cfg(),
    );
    assert_eq!(east.turn_sign, 1.0);
    assert!(east.loiter_center_ne_m.y > 0.0);
    let west = LandingGeometry::new(
        runway(),
        &at(-5000.0, -4000.0, 1500.0, 0.0),
        [0.0, 0.0],
        &g,
        &cfg(),
    );
    assert_eq!(west.turn_sign, -1.0);
    for geo in [east, west] {
        // U is on the circle, the radius there is perpendicular to the final.
        let r = geo.approach_start_ne_m - geo.loiter_center_ne_m;
        assert!((r.norm() - geo.loiter_radius_m).abs() < 1e-9);
        assert!(r.dot(&geo.runway.dir()).abs() < 1e-9);
        // And U is L₀ before the aim point on the centreline.
        let (_, cross) = geo.runway.along_cross(geo.approach_start_ne_m);
        assert!(cross.abs() < 1e-9);
        assert!(
            ((geo.aim_ne_m - geo.approach_start_ne_m).norm() - geo.final_length_m).abs() < 1e-9
        );
    }
}

#[test]
fn a_high_start_far_away_cruises_then_loiters() {
    let g = glider();
    let start = at(-8000.0, 3000.0, 2500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let mut gd = Guidance::new(geo, &start, cfg());
    assert_eq!(gd.update(&start, [0.0, 0.0], &g).phase, Phase::Cruise);
    // Arriving at the circle with plenty of height: loiter.
    let near = at(
        geo.loiter_center_ne_m.x - geo.loiter_radius_m,
        geo.loiter_center_ne_m.y,
        2000.0,
        0.0,
    );
    let out = gd.update(&near, [0.0, 0.0], &g);
    assert_eq!(out.phase, Phase::Loiter);
    assert!(out.bank_ff_rad > 0.0, "clockwise loiter banks right");
    assert!(gd.margin_m().unwrap() > 1000.0);
}

#[test]
fn the_cruise_meets_the_circle_on_a_tangent_in_the_turn_direction() {
    let g = glider();
    for (n, e) in [(-8000.0, 3000.0), (-6000.0, -4000.0), (4000.0, 6000.0)] {
        // Given the aircraft far from the circle,
        let start = at(n, e, 2500.0, 0.0);
        let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
        let (c, r) = (geo.loiter_center_ne_m, geo.loiter_radius_m);
        // when the cruise's end is placed, then it is on the circle,
        let t = geo.entry_tangent(start.pos_ne_m());
        assert!(((t - c).norm() - r).abs() < 1e-6, "{t:?}");
        // the line to it touches the circle there (perpendicular radius),
        let arrive = t - start.pos_ne_m();
        assert!(arrive.dot(&(t - c)).abs() < 1e-6 * arrive.norm() * r);
        // and it arrives turning the circle's way (clockwise: the radius
        // turns right of the arrival direction).
        let cross = arrive.x * (t - c).y - arrive.y * (t - c).x;
        assert!(geo.turn_sign * cross < 0.0, "{cross} {}", geo.turn_sign);
    }
    // Inside the circle there is no tangent: the centre.
    let start = at(-8000.0, 3000.0, 2500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let c = geo.loiter_center_ne_m;
    let inside = c + Vector2::new(0.5 * geo.loiter_radius_m, 0.0);
    assert_eq!(geo.entry_tangent(inside), c);
}

#[test]
fn entering_the_circle_across_it_leaves_the_turn_to_the_course_loop() {
    // Given a clockwise circle entered at its west point,
    let g = glider();
    let start = at(-8000.0, 3000.0, 2500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let west = |heading_rad: f64| {
        at(
            geo.loiter_center_ne_m.x,
            geo.loiter_center_ne_m.y - geo.loiter_radius_m,
            2000.0,
            heading_rad,
        )
    };
    let ff = |heading_rad: f64| {
        let mut gd = Guidance::new(geo, &start, cfg());
        let out = gd.update(&west(heading_rad), [0.0, 0.0], &g);
        assert_eq!(out.phase, Phase::Loiter);
        (out.bank_ff_rad, out.course_sp_rad)
    };
    // when it flies along the circle (north), then nearly the full
    // feed-forward (the carrot leads it by λ);
    let (along, course_along) = ff(0.0);
    assert!(along > 0.2, "{along}");
    // heading for the centre (east), then only the share of it that the
    // course error's cosine leaves (the loop asks for a left turn here);
    let (across, course_sp) = ff(std::f64::consts::FRAC_PI_2);
    let share = wrap_pi(course_sp - std::f64::consts::FRAC_PI_2)
        .cos()
        .max(0.0);
    let share_along = wrap_pi(course_along).cos();
    assert!(
        (across / along - share / share_along).abs() < 1e-9,
        "{across} {along} {share} {share_along}"
    );
    assert!(across < 0.5 * along, "{across}");
    // heading the wrong way round (south), then none.
    assert_eq!(ff(std::f64::consts::PI).0, 0.0);
}

#[test]
fn cutting_across_beside_the_final_joins_the_final_not_its_start() {
    // Given an aircraft too low for any pattern, beside the final's first
    // half and past U, heading away from the runway,
    let g = glider();
    let start = at(-8000.0, 3000.0, 2500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let u = geo.approach_start_ne_m;
    let beside = at(u.x + 300.0, u.y + 400.0, 150.0, std::f64::consts::PI);
    let mut gd = Guidance::new(geo, &start, cfg());
    // when guidance cuts to the final, then it takes the final's own line.
    assert_eq!(gd.update(&beside, [0.0, 0.0], &g).phase, Phase::Approach);
    assert!(matches!(gd.leg(), Leg::Final { .. }), "{:?}", gd.leg());
}

#[test]
fn an_intercept_flown_past_its_end_turns_onto_the_final() {
    // Given an intercept begun north-east of U, low,
    let g = glider();
    let start = at(-8000.0, 3000.0, 2500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let u = geo.approach_start_ne_m;
    let from = at(u.x + 1500.0, u.y + 3000.0, 300.0, 0.0);
    let mut gd = Guidance::new(geo, &start, cfg());
    gd.update(&from, [0.0, 0.0], &g);
    assert!(matches!(gd.leg(), Leg::Intercept { .. }), "{:?}", gd.leg());
    // when the aircraft is 300 m beyond U on the line's extension (more than
    // a look-ahead from U, behind it, not beside the final),
    let line = (u - from.pos_ne_m()).normalize();
    let beyond = u + 300.0 * line;
    assert!((beyond - u).norm() > cfg().lookahead_m && (beyond - u).dot(&runway().dir()) < 0.0);
    gd.update(&at(beyond.x, beyond.y, 250.0, 0.0), [0.0, 0.0], &g);
    // then it is on the final, not chasing the line away from the runway.
    assert!(matches!(gd.leg(), Leg::Final { .. }), "{:?}", gd.leg());
}

#[test]
fn a_low_start_skips_the_loiter() {
    let g = glider();
    // 3 km out, only 350 m up: no pattern, straight for the final.
    let start = at(-3000.0, 2000.0, 450.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let mut gd = Guidance::new(geo, &start, cfg());
    let out = gd.update(&start, [0.0, 0.0], &g);
    assert_eq!(out.phase, Phase::Approach);
    assert!(matches!(gd.leg(), Leg::Intercept { .. }));
    assert!(
        gd.margin_m().unwrap() < 0.0,
        "short of energy: negative margin"
    );
}

#[test]
fn the_spiral_ends_at_the_downwind_point_with_a_stretch_for_the_surplus() {
    let g = glider();
    let start = at(-8000.0, 3000.0, 2500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let mut gd = Guidance::new(geo, &start, cfg());
    let near = at(
        geo.loiter_center_ne_m.x - geo.loiter_radius_m,
        geo.loiter_center_ne_m.y,
        2000.0,
        0.0,
    );
    gd.update(&near, [0.0, 0.0], &g);
    // Given the aircraft at U' heading south with 100 m above z_a.
    let surplus = 100.0;
    let u2 = geo.downwind_start_ne_m;
    let s = at(
        u2.x,
        u2.y,
        geo.cutoff_height_m + surplus,
        std::f64::consts::PI,
    );
    let out = gd.update(&s, [0.0, 0.0], &g);
    // Then the pattern starts with a downwind leg that flies the surplus off.
    assert_eq!(out.phase, Phase::Approach);
    match gd.leg() {
        Leg::Downwind { length_m } => {
            let expected = surplus / (geo.final_slope + geo.downwind_slope);
            assert!(
                (length_m - expected).abs() < 1e-9,
                "{length_m} vs {expected}"
            );
        }
        other => panic!("expected downwind, got {other:?}"),
    }
    // And with more than a lap of surplus it keeps circling instead.
    let mut gd2 = Guidance::new(geo, &start, cfg());
    gd2.update(&near, [0.0, 0.0], &g);
    let high = at(
        u2.x,
        u2.y,
        geo.cutoff_height_m + geo.lap_loss_m() + 50.0,
        std::f64::consts::PI,
    );
    assert_eq!(gd2.update(&high, [0.0, 0.0], &g).phase, Phase::Loiter);
}

/// A glide from far away, its geometry, and the point `metres` along its
/// circle past U' (negative: before it).
fn joining_the_circle() -> (
    GliderParams,
    GliderState,
    LandingGeometry,
    impl Fn(f64) -> Vector2<f64>,
) {
    let g = glider();
    let start = at(-8000.0, 3000.0, 2500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let past_u2 = move |metres: f64| {
        let (c, r) = (
            geo.loiter_center_ne_m,
            geo.downwind_start_ne_m - geo.loiter_center_ne_m,
        );
        let rotated = |rad: f64| {
            let (sin, cos) = rad.sin_cos();
            c + Vector2::new(r.x * cos - r.y * sin, r.x * sin + r.y * cos)
        };
        // The turn's way round: past U' the arc left to it is most of a lap.
        let rad = metres.abs() / geo.loiter_radius_m;
        [rad, -rad]
            .into_iter()
            .map(rotated)
            .find(|&p| (geo.arc_to_downwind(p) > std::f64::consts::PI) == (metres >= 0.0))
            .unwrap()
    };
    (g, start, geo, past_u2)
}

#[test]
fn joining_the_circle_just_past_the_downwind_point_takes_the_leg_not_a_lap() {
    // Given a glide cruising to its circle with 100 m above z_a,
    let (g, start, geo, past_u2) = joining_the_circle();
    let surplus = 100.0;
    let expected = surplus / (geo.final_slope + geo.downwind_slope);
    let join = |metres: f64| {
        let p = past_u2(metres);
        let mut gd = Guidance::new(geo, &start, cfg());
        let s = at(
            p.x,
            p.y,
            geo.cutoff_height_m + surplus,
            std::f64::consts::PI,
        );
        let phase = gd.update(&s, [0.0, 0.0], &g).phase;
        (gd, phase)
    };
    // when it reaches the circle a few metres before U' or after it (the
    // join point of a cruise that arrives nearly along the circle there
    // falls on either side from one re-plan to the next),
    for metres in [-20.0, -8.0, -1.0, 1.0, 8.0, 20.0] {
        let (gd, phase) = join(metres);
        // then it is the same pattern either way: the downwind leg for the
        // surplus, and the same margin, not one a lap's height lower.
        assert_eq!(phase, Phase::Approach, "{metres} m");
        match gd.leg() {
            Leg::Downwind { length_m } => {
                assert!((length_m - expected).abs() < 1e-6, "{metres} m: {length_m}")
            }
            other => panic!("{metres} m: {other:?}"),
        }
        let margin = gd.margin_m().unwrap();
        assert!(
            (margin - surplus).abs() < 5.0,
            "{metres} m: margin {margin}"
        );
    }
    // Beyond the exit window past U' the way round is a lap, and charged.
    let window_m = (cfg().lookahead_m / geo.loiter_radius_m).clamp(0.05, 0.5) * geo.loiter_radius_m;
    let (gd, phase) = join(window_m + 10.0);
    assert_eq!(phase, Phase::Loiter);
    let margin = gd.margin_m().unwrap();
    assert!(margin < surplus - 0.5 * geo.lap_loss_m(), "margin {margin}");
}

#[test]
fn flare_below_the_flare_height_and_phases_never_go_back() {
    let g = glider();
    let start = at(-2500.0, 0.0, 100.0 + 200.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let mut gd = Guidance::new(geo, &start, cfg());
    assert_eq!(gd.update(&start, [0.0, 0.0], &g).phase, Phase::Approach);
    let low = at(-100.0, 0.0, 100.0 + g.flare_height_m - 0.5, 0.0);
    let out = gd.update(&low, [0.0, 0.0], &g);
    assert_eq!(out.phase, Phase::Flare);
    assert_eq!(
        out.airspeed_sp_mps,
        g.touchdown_airspeed_mps.max(g.min_airspeed_mps)
    );
    // A gust that lifts it back above the flare height, or a position far
    // away and high, never brings an earlier phase back.
    for s in [
        at(-100.0, 0.0, 100.0 + 50.0, 0.0),
        at(-9000.0, 4000.0, 3000.0, 1.0),
    ] {
        assert_eq!(gd.update(&s, [0.0, 0.0], &g).phase, Phase::Flare);
    }
}

#[test]
fn the_flare_law_starts_from_the_sink_the_flare_began_with() {
    let g = glider();
    let glide_sink = g.sink_tas_mps(g.best_glide_mps, 0.0, runway().height_m);
    let start = at(-2500.0, 0.0, 100.0 + 200.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    // The law's vertical speed at the flare height for an aircraft that
    // reached it sinking at `sink_mps`.
    let first_climb_sp = |sink_mps: f64| {
        let mut gd = Guidance::new(geo, &start, cfg());
        gd.update(&start, [0.0, 0.0], &g);
        let h = 100.0 + g.ground_clearance_m + g.flare_height_m - 0.01;
        let mut s = at(-100.0, 0.0, h, 0.0);
        s.climb_mps = -sink_mps;
        let out = gd.update(&s, [0.0, 0.0], &g);
        assert_eq!(out.phase, Phase::Flare);
        -out.climb_sp_mps.expect("a flare law")
    };
    // Given an aircraft that held its path down to the flare sinking at
    // 2.5 m/s (the glide sinks 3.7), when the flare begins, then the law
    // asks for about the sink it has (no nose-down to reach the glide's);
    assert!(glide_sink > 3.0, "{glide_sink}");
    assert!(
        (first_climb_sp(2.5) - 2.5).abs() < 0.05,
        "{}",
        first_climb_sp(2.5)
    );
    // sinking faster than the glide (a downdraft), the glide's, which the
    // flare then reduces;
    assert!((first_climb_sp(5.0) - glide_sink).abs() < 0.05);
    // and a gust's momentary 0.5 m/s does not make a steep flare: half the
    // glide's at least.
    assert!((first_climb_sp(0.5) - 0.5 * glide_sink).abs() < 0.05);
}

#[test]
fn degenerate_inputs_give_finite_outputs() {
    let g = glider();
    let start = at(0.0, 0.0, 500.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let mut gd = Guidance::new(geo, &start, cfg());
    for s in [
        at(f64::NAN, 0.0, 500.0, 0.0),
        at(0.0, 0.0, f64::NAN, 0.0),
        at(
            geo.loiter_center_ne_m.x,
            geo.loiter_center_ne_m.y,
            2000.0,
            0.0,
        ),
    ] {
        let out = gd.update(&s, [f64::NAN, 3.0], &g);
        assert!(
            out.course_sp_rad.is_finite()
                && out.airspeed_sp_mps.is_finite()
                && out.bank_ff_rad.is_finite()
        );
    }
}

/// A guidance that began the downwind leg at U' with 100 m to spare, in
/// air sinking at `sink_mps` as measured (`Guidance::set_sinking_air`).
struct DownwindCase {
    g: GliderParams,
    start: GliderState,
    geo: LandingGeometry,
    /// U', the downwind start; south, the leg's direction.
    u2: Vector2<f64>,
    south: f64,
    /// Height at U', m; the leg's planned length, m.
    h0: f64,
    planned: f64,
}

impl DownwindCase {
    fn new() -> Self {
        let g = glider();
        let start = at(-8000.0, 3000.0, 2500.0, 0.0);
        let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
        Self {
            u2: geo.downwind_start_ne_m,
            south: std::f64::consts::PI,
            h0: geo.cutoff_height_m + 100.0,
            planned: 100.0 / (geo.final_slope + geo.downwind_slope),
            g,
            start,
            geo,
        }
    }

    fn on_downwind(&self, sink_mps: f64) -> Guidance {
        let geo = self.geo;
        let near = at(
            geo.loiter_center_ne_m.x - geo.loiter_radius_m,
            geo.loiter_center_ne_m.y,
            2000.0,
            0.0,
        );
        let mut gd = Guidance::new(geo, &self.start, cfg());
        gd.set_sinking_air(sink_mps);
        gd.update(&near, [0.0, 0.0], &self.g);
        gd.update(
            &at(self.u2.x, self.u2.y, self.h0, self.south),
            [0.0, 0.0],
            &self.g,
        );
        assert!(matches!(gd.leg(), Leg::Downwind { .. }));
        gd
    }
}

#[test]
fn the_downwind_leg_follows_the_height_actually_lost_on_it() {
    let case = DownwindCase::new();
    let (g, geo, u2, south) = (case.g.clone(), case.geo, case.u2, case.south);
    let (h0, planned) = (case.h0, case.planned);
    // Given a guidance that began the downwind leg at U' with 100 m to spare.
    let on_downwind = || case.on_downwind(0.0);
    let along = 0.6 * planned;
    let height_on_slope = h0 - along * geo.downwind_slope;
    // When the aircraft is 60 % along and has lost what the slope says,
    // then the leg goes on to its planned length.
    let mut still = on_downwind();
    still.update(
        &at(u2.x - along, u2.y, height_on_slope, south),
        [0.0; 2],
        &g,
    );
    assert!(
        matches!(still.leg(), Leg::Downwind { .. }),
        "{:?}",
        still.leg()
    );
    // When it has lost 60 m more (sinking air), then the base turn begins
    // at once, abeam of where it is.
    let mut sunk = on_downwind();
    sunk.update(
        &at(u2.x - along, u2.y, height_on_slope - 60.0, south),
        [0.0; 2],
        &g,
    );
    match sunk.leg() {
        Leg::Base { center_ne_m, .. } => {
            let abeam = geo.loiter_center_ne_m - along * runway().dir();
            assert!((center_ne_m - abeam).norm() < 1e-6, "{center_ne_m:?}");
        }
        other => panic!("expected the base turn, got {other:?}"),
    }
    // When it has lost 40 m less (rising air), then the leg is stretched by
    // the length that flies those 40 m off: past the planned end it goes on.
    let mut lifted = on_downwind();
    let stretch = 40.0 / (geo.final_slope + geo.downwind_slope);
    let beyond = planned + 0.5 * stretch;
    lifted.update(
        &at(
            u2.x - beyond,
            u2.y,
            h0 - beyond * geo.downwind_slope + 40.0,
            south,
        ),
        [0.0; 2],
        &g,
    );
    assert!(
        matches!(lifted.leg(), Leg::Downwind { .. }),
        "{:?}",
        lifted.leg()
    );
    let corrected =
        lifted.downwind_length_m(planned, beyond, h0 - beyond * geo.downwind_slope + 40.0);
    assert!(
        (corrected - (planned + stretch)).abs() < 1e-6,
        "{corrected}"
    );
}

#[test]
fn measured_sinking_air_turns_the_base_early_for_what_the_rest_of_the_pattern_will_lose() {
    let case = DownwindCase::new();
    let (g, geo, u2, south) = (case.g.clone(), case.geo, case.u2, case.south);
    let (h0, planned) = (case.h0, case.planned);
    let on_downwind = |sink_mps: f64| case.on_downwind(sink_mps);
    // Given the aircraft 30 % along the leg, on its slope.
    let along = 0.3 * planned;
    let s = at(u2.x - along, u2.y, h0 - along * geo.downwind_slope, south);
    // When the air is still, the leg goes on.
    let mut still = on_downwind(0.0);
    still.update(&s, [0.0; 2], &g);
    assert!(
        matches!(still.leg(), Leg::Downwind { .. }),
        "{:?}",
        still.leg()
    );
    // When it sinks at 1 m/s, the rest of the pattern (the leg left, the
    // base, the final: about 70 s) would cost about 70 m: more than the
    // 70 % of the 100 m surplus still in hand, so the base turn begins now.
    let rest_m =
        (planned - along) + std::f64::consts::PI * geo.loiter_radius_m + geo.final_length_m;
    let v_tas = g.tas(g.best_glide_mps, s.height_m);
    assert!(
        rest_m / v_tas > 0.7 * 100.0,
        "the case needs a debt above the surplus left"
    );
    let mut sunk = on_downwind(1.0);
    sunk.update(&s, [0.0; 2], &g);
    assert!(matches!(sunk.leg(), Leg::Base { .. }), "{:?}", sunk.leg());
    // Rising air is not relied on; a non-finite reading is none.
    let mut gd = Guidance::new(geo, &case.start, cfg());
    gd.set_sinking_air(-2.0);
    assert_eq!(gd.sinking_air_mps(), 0.0);
    gd.set_sinking_air(f64::NAN);
    assert_eq!(gd.sinking_air_mps(), 0.0);
}

/// The straight-in final `cfg` flies to the northbound runway from 6 km
/// out, 20 m above its path: the geometry and the guidance, on the final.
fn on_straight_in_final(cfg: GuidanceConfig) -> (LandingGeometry, Guidance) {
    let g = glider();
    let probe = at(-6000.0, 0.0, 1000.0, 0.0);
    let geo = LandingGeometry::new(runway(), &probe, [0.0, 0.0], &g, &cfg);
    let start = at(-6000.0, 0.0, path_height(&geo, -6000.0) + 20.0, 0.0);
    let mut gd = Guidance::new(geo, &start, cfg);
    gd.update(&start, [0.0; 2], &g);
    assert!(matches!(gd.leg(), Leg::Final { .. }), "{:?}", gd.leg());
    (geo, gd)
}

/// The final's planned path above `north_m` on the centreline, m.
fn path_height(geo: &LandingGeometry, north_m: f64) -> f64 {
    geo.contact_height_m + geo.final_path_height_m(geo.aim_ne_m.x - north_m)
}

#[test]
fn the_output_says_when_the_s_turns_command_the_course() {
    let g = glider();
    let cfg = GuidanceConfig {
        s_turn_max_rad: 60f64.to_radians(),
        final_slope_margin_frac: 0.3,
        ..cfg()
    };
    // Given the aircraft on a straight-in final to a northbound runway,
    let (geo, mut gd) = on_straight_in_final(cfg);
    let path_at = |north_m: f64| path_height(&geo, north_m);
    // when it is 20 m above the path far out, the S-turns fly the course
    // (the follower starts its course integrator again when they end);
    let high = gd.update(
        &at(-5500.0, 0.0, path_at(-5500.0) + 20.0, 0.0),
        [0.0; 2],
        &g,
    );
    assert!(high.s_turning);
    assert!(wrap_pi(high.course_sp_rad - runway().heading_rad).abs() > 0.1);
    // when it is on the path, or high inside the short final, they do not.
    let on = gd.update(&at(-5000.0, 0.0, path_at(-5000.0), 0.0), [0.0; 2], &g);
    assert!(!on.s_turning);
    let n_short = geo.aim_ne_m.x - 0.5 * geo.short_final_m;
    let short = gd.update(
        &at(n_short, 0.0, path_at(n_short) + 20.0, 0.0),
        [0.0; 2],
        &g,
    );
    assert!(!short.s_turning);
}

/// The shipped S-turns: 60°, wide to 85°, on a final with a 30 % margin.
fn weaving_cfg() -> GuidanceConfig {
    GuidanceConfig {
        s_turn_max_rad: 60f64.to_radians(),
        s_turn_wide_max_rad: 85f64.to_radians(),
        final_slope_margin_frac: 0.3,
        ..cfg()
    }
}

#[test]
fn far_above_the_final_s_turns_open_wider_with_room_to_come_back() {
    let g = glider();
    let cfg = weaving_cfg();
    // Given the aircraft on a straight-in final to a northbound runway,
    let (geo, _) = on_straight_in_final(cfg);
    let path_at = |north_m: f64| path_height(&geo, north_m);
    let offset_at = |cfg: GuidanceConfig, north_m: f64, east_m: f64, high_m: f64| {
        let (_, mut gd) = on_straight_in_final(cfg);
        let out = gd.update(
            &at(north_m, east_m, path_at(north_m) + high_m, 0.0),
            [0.0; 2],
            &g,
        );
        assert!(out.s_turning);
        wrap_pi(out.course_sp_rad - runway().heading_rad)
            .abs()
            .to_degrees()
    };
    let offset_deg = |cfg, north_m, high_m| offset_at(cfg, north_m, 0.0, high_m);
    // four turn radii before the S-turns stop,
    let r = geo.loiter_radius_m;
    let stop_north = geo.aim_ne_m.x - geo.short_final_m;
    let weave = stop_north - 4.0 * r;
    // when it is 12 m high, they weave at their usual largest offset;
    assert!((offset_deg(cfg, weave, 12.0) - 60.0).abs() < 1e-6);
    // 27 m high (half a band more), half way to 85°;
    assert!((offset_deg(cfg, weave, 27.0) - 72.5).abs() < 1e-6);
    // 150 m high, at 85°;
    assert!((offset_deg(cfg, weave, 150.0) - 85.0).abs() < 1e-6);
    // 300 m beside the centreline, less: the way back costs height (0.8 m
    // of track a metre, at the final's slope: 33 m, the opening's 15 m and
    // more);
    assert!((offset_at(cfg, weave, 300.0, 27.0) - 60.0).abs() < 1e-6);
    // within a turn radius of the stop, heading back to the centreline
    // (left of it, the first leg heading right), only by the room left to
    // come back (a fifth of a radius: a fifth of the opening);
    let near = offset_at(cfg, stop_north - 0.3 * r, -0.1 * r, 150.0);
    assert!((near - 65.0).abs() < 1e-6, "{near:.1}°");
    // and turned off, never beyond the usual offset.
    let off = GuidanceConfig {
        s_turn_wide_max_rad: 0.0,
        ..cfg
    };
    assert!((offset_deg(off, weave, 150.0) - 60.0).abs() < 1e-6);
}

#[test]
fn the_s_turns_turn_back_while_the_way_back_still_fits_before_the_line_up() {
    let g = glider();
    let cfg = weaving_cfg();
    let (geo, _) = on_straight_in_final(cfg);
    let path_at = |north_m: f64| path_height(&geo, north_m);
    let r = geo.loiter_radius_m;
    let aim_north = geo.aim_ne_m.x;
    assert!(geo.short_final_m < 3.5 * r, "the S-turns stop closer in");
    // Given an aircraft 12 m above the final's path (the usual S-turns at
    // 60°, reversing half a turn radius out), heading out to the right
    // (the first leg),
    let course_in = |to_go_m: f64, east_m: f64, tailwind_mps: f64| {
        let (_, mut gd) = on_straight_in_final(cfg);
        let north_m = aim_north - to_go_m;
        let out = gd.update(
            &at(north_m, east_m, path_at(north_m) + 12.0, 0.0),
            [tailwind_mps, 0.0],
            &g,
        );
        out.s_turning
            .then(|| wrap_pi(out.course_sp_rad - runway().heading_rad).to_degrees())
    };
    let course_at = |to_go_m: f64, east_m: f64| course_in(to_go_m, east_m, 0.0);
    // when the way back fits before the aircraft is to be lined up, a turn
    // radius before the aim point (the half turn, the leg back and the turn
    // onto the centreline: 3 r sin 60° + 0.2 r / tan 60°, 2.71 r), it goes
    // on out;
    let out = course_at(3.8 * r, 0.2 * r).unwrap();
    assert!((out - 60.0).abs() < 1e-6, "{out:.1}°");
    // when it no longer does, it turns back at a fifth of a radius out,
    // not at the half radius;
    let back = course_at(3.65 * r, 0.2 * r).unwrap();
    assert!((back + 60.0).abs() < 1e-6, "{back:.1}°");
    // and heading out with no room for a leg even from the centreline
    // (3 r sin 60° = 2.6 r), the S-turns are over: the carrot lines it up.
    assert_eq!(course_at(3.5 * r, 0.0), None);
    // Heading back in (left of the centreline), the leg back is flown.
    let inbound = course_at(3.5 * r, -0.2 * r).unwrap();
    assert!((inbound - 60.0).abs() < 1e-6, "{inbound:.1}°");
    // In a 10 m/s tailwind, which carries it about a radius further along
    // while it comes back, the S-turns are over where in still air they
    // went on. (A headwind's shorter way back keeps paper weather 1 in the
    // first half of its runway: `tests/planner.rs`.)
    assert_eq!(course_in(3.8 * r, 0.2 * r, 10.0), None);
}

#[test]
fn the_flare_is_flown_on_the_height_of_the_wheels_not_of_the_reported_position() {
    // Given the c172p, whose reported position (its centre of gravity in
    // JSBSim) stands its ground clearance above its wheels,
    let g = glider();
    assert!((g.ground_clearance_m - 1.3).abs() < 1e-9);
    let start = at(-2500.0, 0.0, 100.0 + 200.0, 0.0);
    let geo = LandingGeometry::new(runway(), &start, [0.0, 0.0], &g, &cfg());
    let mut gd = Guidance::new(geo, &start, cfg());
    gd.update(&start, [0.0, 0.0], &g);
    // when the wheels are just above the flare height, no flare yet, and
    // the height reported is the wheels';
    let above = g.ground_clearance_m + g.flare_height_m + 0.5;
    let out = gd.update(&at(-150.0, 0.0, 100.0 + above, 0.0), [0.0, 0.0], &g);
    assert_ne!(out.phase, Phase::Flare);
    assert!((out.height_agl_m - (g.flare_height_m + 0.5)).abs() < 1e-9);
    // when the position is just above the flare height, the wheels are
    // below it: the flare begins;
    let wheels_in = at(-100.0, 0.0, 100.0 + g.flare_height_m + 0.5, 0.0);
    assert_eq!(gd.update(&wheels_in, [0.0, 0.0], &g).phase, Phase::Flare);
    // and its law reaches the touchdown sink where the wheels meet the
    // runway, not with the clearance still to go (from the position, it
    // asked for 1.3 m / τ more: JSBSim touched down at 1.4 m/s).
    let on_wheels = at(-50.0, 0.0, 100.0 + g.ground_clearance_m, 0.0);
    let out = gd.update(&on_wheels, [0.0, 0.0], &g);
    let glide_sink = g.sink_tas_mps(g.best_glide_mps, 0.0, 100.0);
    let sink_td = 0.5_f64.min(0.5 * glide_sink);
    assert!(
        (out.climb_sp_mps.unwrap() + sink_td).abs() < 1e-9,
        "{:?}",
        out.climb_sp_mps
    );
    assert!(out.height_agl_m.abs() < 1e-9);
}

#[test]
fn an_intercept_joins_its_final_where_the_height_on_board_is_what_the_way_there_needs() {
    // Given a direct approach whose need grows 0.2 m per metre the join is
    // further out (the final's slope and the leg out), 500 m through U at
    // 2000 m before the aim point,
    let need = |join_m: f64| 500.0 + 0.2 * (join_m - 2000.0);
    // when the aircraft has no more than that, then it joins at the
    // nearest join (U, or abeam);
    assert_eq!(
        intercept_join_to_go_m(500.0, 2000.0, 2000.0, 2000.0, need),
        2000.0
    );
    assert_eq!(
        intercept_join_to_go_m(450.0, 2000.0, 2000.0, 2600.0, need),
        2000.0
    );
    // with 100 m more, 500 m further out, from any last join;
    for previous in [2000.0, 2300.0, 4000.0, f64::NAN] {
        let j = intercept_join_to_go_m(600.0, 2000.0, 2000.0, previous, need);
        assert!((j - 2500.0).abs() < 1e-6, "{previous}: {j}");
    }
    // never beyond the stretch's limit, nor with a target that is not a
    // number;
    let far = intercept_join_to_go_m(5000.0, 2000.0, 2000.0, 2000.0, need);
    assert_eq!(far, 2000.0 + INTERCEPT_STRETCH_MAX_M);
    assert_eq!(
        intercept_join_to_go_m(f64::NAN, 2000.0, 2000.0, 2500.0, need),
        2000.0
    );
    // and where further out buys nothing (the need does not grow), it
    // stays where it was.
    let flat = |_: f64| 500.0;
    assert_eq!(
        intercept_join_to_go_m(600.0, 2000.0, 2000.0, 2300.0, flat),
        2300.0
    );
}
