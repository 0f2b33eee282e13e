//! `masc sim --svg`: what a person wants to see — the planned tracks to every
//! site (the paper's "trajectories generated for four different landing
//! sites"), the flown track, the runways, the reachable footprint, and height
//! against distance to go.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::guidance::Runway;
use crate::model::GliderState;
use crate::params::Scenario;
use crate::planner::{self, Plan, TrackPoint};
use crate::sim::{candidates, SimRun};

/// What a plot shows: the plan made at the failure (from `start`) and the
/// track flown, before (`cruise`) and after the failure (`flown`), all in the
/// scenario's local frame.
#[derive(Debug, Clone, Copy)]
pub struct PlotData<'a> {
    pub start: &'a GliderState,
    pub plan: &'a Plan,
    pub cruise: &'a [TrackPoint],
    pub flown: &'a [TrackPoint],
    /// Legend of the flown track.
    pub flown_label: &'a str,
}

impl<'a> From<&'a SimRun> for PlotData<'a> {
    fn from(run: &'a SimRun) -> Self {
        Self {
            start: &run.start,
            plan: &run.plan,
            cruise: &run.cruise,
            flown: run.flight.as_ref().map_or(&[], |f| f.track.as_slice()),
            flown_label: "flown (built-in model, scenario weather)",
        }
    }
}

const PLANNED: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];
const FLOWN: RGBColor = RGBColor(214, 39, 40);

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Corners of a runway rectangle, (east, north) for plotting.
fn runway_outline(r: &Runway) -> Vec<(f64, f64)> {
    let (d, n) = (r.dir(), r.right());
    let w = r.width_m.max(60.0) / 2.0; // drawn at least 60 m wide to be visible
    let corners = [
        (0.0, -w),
        (r.length_m, -w),
        (r.length_m, w),
        (0.0, w),
        (0.0, -w),
    ];
    corners
        .iter()
        .map(|(a, c)| {
            let p = r.threshold_ne_m + *a * d + *c * n;
            (p.y / 1e3, p.x / 1e3)
        })
        .collect()
}

/// Draws the plan and the flight into an SVG file.
///
/// # Errors
/// The file cannot be written or the plot cannot be laid out.
pub fn draw(
    path: &Path,
    scenario: &Scenario,
    setup: &planner::Setup,
    run: &PlotData<'_>,
) -> Result<(), String> {
    let root = SVGBackend::new(path, (1200, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (map, profile) = root.split_vertically(700);
    let (overview, zoom) = map.split_horizontally(600);
    draw_map(&overview, scenario, setup, run, false)?;
    draw_map(&zoom, scenario, setup, run, true)?;
    draw_profile(&profile, run)?;
    root.present().map_err(err)
}

/// The map: everything with the footprint (`zoom` false), or the flown and
/// chosen tracks close up (`zoom` true).
fn draw_map(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    scenario: &Scenario,
    setup: &planner::Setup,
    run: &PlotData<'_>,
    zoom: bool,
) -> Result<(), String> {
    let runways = candidates(scenario);
    let weather = crate::model::weather::WindField::new(
        &scenario.weather,
        scenario.initial.height_m,
        scenario.terrain.height_m,
    );
    let wind = weather.mean_ne_mps(run.start.height_m);
    let ground = runways
        .first()
        .map_or(scenario.terrain.height_m, |c| c.runway.height_m);
    let footprint = planner::footprint(setup, run.start, wind, ground, 72);

    // Bounds over everything drawn, with a margin, equal scale on both axes.
    // Everything on the map in km, (east, north).
    let km = |n: f64, e: f64| (e / 1e3, n / 1e3);
    let mut pts: Vec<(f64, f64)> = Vec::new();
    if zoom {
        pts.extend(run.flown.iter().map(|p| km(p.north_m, p.east_m)));
        pts.extend(
            run.plan
                .chosen()
                .iter()
                .flat_map(|e| e.flight.track.iter())
                .map(|p| km(p.north_m, p.east_m)),
        );
    } else {
        pts.extend(footprint.iter().map(|p| km(p[0], p[1])));
        for e in &run.plan.evaluations {
            pts.extend(e.flight.track.iter().map(|p| km(p.north_m, p.east_m)));
        }
        pts.extend(
            runways
                .iter()
                .map(|c| km(c.runway.threshold_ne_m.x, c.runway.threshold_ne_m.y)),
        );
    }
    pts.extend(run.cruise.iter().map(|p| km(p.north_m, p.east_m)));
    let (mut x0, mut x1, mut y0, mut y1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN, f64::MAX, f64::MIN), |b, p| {
            (b.0.min(p.0), b.1.max(p.0), b.2.min(p.1), b.3.max(p.1))
        });
    let span = ((x1 - x0).max(y1 - y0) * 1.1).max(1.0);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    // Each map is 600 × 700 px: keep kilometres square.
    let (sx, sy) = (span * 600.0 / 700.0 / 2.0, span / 2.0);
    (x0, x1, y0, y1) = (cx - sx, cx + sx, cy - sy, cy + sy);

    let mut chart = ChartBuilder::on(area)
        .caption(
            if zoom {
                "close up: flown and chosen".to_string()
            } else {
                format!("{}: planned tracks, footprint", scenario.name)
            },
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("east (km)")
        .y_desc("north (km)")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;

    if !zoom {
        let mut poly: Vec<(f64, f64)> = footprint.iter().map(|p| km(p[0], p[1])).collect();
        if let Some(first) = poly.first().copied() {
            poly.push(first);
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                poly,
                RGBColor(120, 120, 120).stroke_width(1),
            )))
            .map_err(err)?
            .label("reachable footprint (straight glide)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 120, 120)));
    }

    for (i, e) in run.plan.evaluations.iter().enumerate() {
        if zoom && run.plan.chosen != Some(i) {
            continue;
        }
        let color = PLANNED[i % PLANNED.len()];
        let style = if e.feasible {
            color.stroke_width(2)
        } else {
            color.mix(0.5).stroke_width(1)
        };
        let track: Vec<(f64, f64)> = e
            .flight
            .track
            .iter()
            .map(|p| km(p.north_m, p.east_m))
            .collect();
        let label = match (e.feasible, e.landing_time_s) {
            (true, Some(t)) => format!("{}: planned, {t:.0} s", e.site),
            _ => format!(
                "{}: infeasible ({})",
                e.site,
                e.reason.as_deref().unwrap_or("?")
            ),
        };
        chart
            .draw_series(std::iter::once(PathElement::new(track, style)))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    let chosen_name = run.plan.chosen().map(|e| e.site.clone());
    for c in &runways {
        if zoom && chosen_name.as_ref() != Some(&c.name) {
            continue;
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                runway_outline(&c.runway),
                BLACK.stroke_width(2),
            )))
            .map_err(err)?;
        let t = c.runway.threshold_ne_m;
        chart
            .draw_series(std::iter::once(Text::new(
                c.name.clone(),
                km(t.x, t.y),
                ("sans-serif", 14),
            )))
            .map_err(err)?;
    }
    let flown: Vec<(f64, f64)> = run
        .cruise
        .iter()
        .chain(run.flown.iter())
        .map(|p| km(p.north_m, p.east_m))
        .collect();
    chart
        .draw_series(std::iter::once(PathElement::new(
            flown,
            FLOWN.stroke_width(1),
        )))
        .map_err(err)?
        .label(run.flown_label)
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], FLOWN.stroke_width(2)));
    chart
        .draw_series(std::iter::once(Circle::new(
            km(run.start.north_m, run.start.east_m),
            5,
            FLOWN.filled(),
        )))
        .map_err(err)?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerLeft)
        .draw()
        .map_err(err)?;
    Ok(())
}

/// Height against the distance still to fly, planned and flown.
fn draw_profile(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    run: &PlotData<'_>,
) -> Result<(), String> {
    let to_go = |track: &[TrackPoint]| -> Vec<(f64, f64)> {
        // Distance to go = track length from each point to the end.
        let mut out = Vec::with_capacity(track.len());
        let mut acc = 0.0;
        for w in track.windows(2).rev() {
            acc += (w[1].north_m - w[0].north_m).hypot(w[1].east_m - w[0].east_m);
            out.push((acc / 1000.0, w[0].height_m));
        }
        if let Some(last) = track.last() {
            out.insert(0, (0.0, last.height_m));
        }
        out
    };
    let chosen = run.plan.chosen();
    let planned = chosen.map(|e| to_go(&e.flight.track)).unwrap_or_default();
    let flown = to_go(run.flown);
    let max_x = planned
        .iter()
        .chain(flown.iter())
        .map(|p| p.0)
        .fold(1.0, f64::max);
    let max_y = planned
        .iter()
        .chain(flown.iter())
        .map(|p| p.1)
        .fold(100.0, f64::max);
    let mut chart = ChartBuilder::on(area)
        .caption("height against distance to go", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..max_x * 1.02, 0.0..max_y * 1.05)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("distance to go along the track (km)")
        .y_desc("height (m)")
        .draw()
        .map_err(err)?;
    if let Some(e) = chosen {
        chart
            .draw_series(LineSeries::new(planned, PLANNED[0].stroke_width(2)))
            .map_err(err)?
            .label(format!("planned to {}", e.site))
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], PLANNED[0].stroke_width(2))
            });
    }
    chart
        .draw_series(LineSeries::new(flown, FLOWN.stroke_width(1)))
        .map_err(err)?
        .label("flown")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], FLOWN.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)?;
    Ok(())
}
