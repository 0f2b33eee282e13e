//! The executive: the only module that takes or gives back control.
//!
//! Top level: Monitoring → Planning → Gliding(phase) → Landed, and
//! HandedBack from any of them. Underneath, who commands the aircraft
//! (`Authority`): nobody, priming (PX4: setpoints before the switch),
//! requesting the guided mode, in control, or suspended (link lost or
//! telemetry stale — the autopilot's own failsafe flies).
//!
//! Pure like the cores it drives: telemetry, heartbeats, ACKs, plan results
//! and wall-clock ticks in; MAVLink messages and event notes out. The clock
//! that steps the glide is the vehicle's (DESIGN.md, "The clock"); wall time
//! only times link health, command retries and the STATUSTEXT rate.

pub mod context;
pub mod decision;
pub mod glide;
pub mod ground;
pub mod netto;
pub mod roughness;

use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavCmd, MavResult, MavSeverity, COMMAND_ACK_DATA};
use serde::Serialize;
use serde_json::json;
use tokio::time::Instant;

use crate::audit::Note;
use crate::control::AttitudeTarget;
use crate::guidance::Phase;
use crate::link::commands::{
    attitude_target, change_course, is_guided_mode, named_value, set_guided_mode, set_mode,
};
use crate::link::{ComponentAddr, Flavour, MavMessage};
use crate::monitor::{Health, Transition};
use crate::params::daemon::{ExecutiveParams, RecoveryAction};
use crate::params::{AircraftProfile, DaemonParams, SiteSet};
use crate::planner::SiteEvaluation;
use crate::rally::{RallyField, RallyPoint};
use crate::telemetry::state::LandedState;
use crate::telemetry::VehicleState;
use crate::units::G_MPS2;
pub use context::{GlideContext, PlanJob, PlanReason, PlanResult, WindMean};
use decision::{Decision, DecisionRules, SiteDecisions, Verdict};
pub use glide::LiveGlide;
use ground::GroundLink;
use netto::VerticalAir;
use roughness::AirRoughness;

/// A control step runs when this fraction of the setpoint period has passed
/// (vehicle time), so telemetry at exactly the setpoint rate steps every frame
/// despite jitter in its timestamps.
const STEP_PERIOD_TOLERANCE: f64 = 0.8;
/// With no site feasible, another infeasible site is taken only if it
/// misses by this much less than the current one, m.
const SWITCH_HYSTERESIS_M: f64 = 20.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Monitoring,
    Planning,
    Gliding,
    Landed,
    HandedBack,
}

/// Why the daemon stopped commanding for good (this failure).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum HandBack {
    /// A mode the daemon did not ask for: a pilot (or the autopilot's own
    /// failsafe) took over.
    ModeChanged {
        mode: String,
    },
    RcOverride {
        channel: u8,
        pwm_us: u16,
    },
    EngineRecovered,
    /// The autopilot refused or never confirmed the guided mode.
    TakeoverRefused {
        attempts: u32,
        last_result: Option<String>,
    },
    /// No site to fly to.
    NoLandingSite,
    /// This autopilot's guided mode is not known.
    UnsupportedAutopilot,
    /// The autopilot's clock went back: it restarted, and flies in its own
    /// boot mode with none of our targets.
    AutopilotRebooted,
    Shutdown,
}

impl HandBack {
    fn short(&self) -> String {
        match self {
            HandBack::ModeChanged { mode } => format!("mode {mode}"),
            HandBack::RcOverride { .. } => "RC override".into(),
            HandBack::EngineRecovered => "engine back".into(),
            HandBack::TakeoverRefused { .. } => "takeover refused".into(),
            HandBack::NoLandingSite => "no landing site".into(),
            HandBack::UnsupportedAutopilot => "unsupported autopilot".into(),
            HandBack::AutopilotRebooted => "autopilot rebooted".into(),
            HandBack::Shutdown => "shutdown".into(),
        }
    }
}

/// Why commanding paused without handing back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Suspension {
    LinkLost,
    TelemetryStale,
}

/// Who commands the aircraft.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Authority {
    Idle,
    /// PX4: setpoints stream before OFFBOARD is asked for.
    Priming {
        since_t_s: f64,
    },
    /// The guided mode was asked for; `deadline` for its confirmation.
    Requesting {
        attempt: u32,
        deadline: Instant,
    },
    InControl,
    /// Mode still ours as far as we know, but nothing is sent.
    Suspended {
        why: Suspension,
        /// A HEARTBEAT has been heard since (link-loss suspensions resume
        /// only on the mode a fresh heartbeat shows).
        heard_since: bool,
        /// Takeover not yet confirmed when the suspension began.
        was_requesting: bool,
    },
}

impl Authority {
    fn streams(self) -> bool {
        matches!(
            self,
            Authority::Priming { .. } | Authority::Requesting { .. } | Authority::InControl
        )
    }
}

/// Counters for the snapshot.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct ExecStats {
    pub targets_sent: u64,
    pub targets_resent_by_guard: u64,
    pub heading_commands: u64,
    pub heading_refused: u64,
    /// Largest wall-clock gap between two targets while in control, s.
    pub max_target_gap_s: f64,
    pub replans: u64,
    pub site_switches: u64,
    pub statustext_sent: u64,
    pub statustext_dropped: u64,
}

/// The executive's view for the snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct ExecStatus {
    pub stage: Stage,
    pub phase: Option<Phase>,
    pub authority: String,
    pub site: Option<String>,
    pub margin_m: Option<f64>,
    /// From the latest control step.
    pub height_agl_m: Option<f64>,
    pub distance_to_go_m: Option<f64>,
    pub stats: ExecStats,
}

#[derive(Debug)]
pub struct Executive {
    cfg: ExecutiveParams,
    stale_after_s: f64,
    setpoint_period_s: f64,
    replan_period_s: f64,
    on_recovery: RecoveryAction,
    flavour: Flavour,
    autopilot: ComponentAddr,
    params: DaemonParams,
    profile: AircraftProfile,
    sites: Option<SiteSet>,
    /// The autopilot's rally list (`set_rally_points`): landing fields at
    /// the next failure.
    rally_points: Vec<RallyPoint>,

    stage: Stage,
    authority: Authority,
    context: Option<Arc<GlideContext>>,
    glide: Option<LiveGlide>,
    /// The autopilot's wind estimate, averaged: what plans and guidance use.
    wind_mean: WindMean,
    /// How rough the air is, from the reported airspeed: raises the plan's sink.
    roughness: AirRoughness,
    /// The vertical air of the glide so far, from its energy (`netto`).
    vertical_air: VerticalAir,
    /// custom_mode of the latest HEARTBEAT.
    mode: Option<u32>,
    mode_name: String,
    /// The mode to give back on a clean hand-back.
    mode_before_takeover: Option<u32>,
    /// Plan jobs: the last id issued, the one whose result is awaited (older
    /// results are dropped), and the job not yet handed to the caller.
    next_job_id: u64,
    awaited_job: Option<u64>,
    pending_job: Option<PlanJob>,
    /// Vehicle times of the last re-plan request, NAMED_VALUE_FLOATs and
    /// heading command (their periods are in vehicle time).
    last_replan_t_s: f64,
    last_named_value_t_s: f64,
    last_heading_cmd_t_s: f64,
    /// The last target and the heading it was sent with, for the gap guard.
    last_target: Option<(AttitudeTarget, f64)>,
    /// Wall times of the last target sent and the last usable clock frame
    /// (link health is wall time).
    last_target_wall: Option<Instant>,
    last_clock_wall: Option<Instant>,
    /// Latest vehicle time seen.
    last_t_s: f64,
    /// The last refusal's result, for the hand-back note.
    last_refusal: Option<String>,
    /// The plan made at the failure (plots, reports).
    first_plan: Option<PlanResult>,
    /// The verdict history of this glide's sites: whether a re-plan changes
    /// the site flown (`decision`).
    decisions: Option<SiteDecisions>,
    /// The latest "keeping the site although…" has been said (STATUSTEXT).
    stay_said: bool,
    ground: GroundLink,
    stats: ExecStats,
    out: Vec<MavMessage>,
    notes: Vec<Note>,
}

impl Executive {
    pub fn new(
        params: DaemonParams,
        profile: AircraftProfile,
        sites: Option<SiteSet>,
        flavour: Flavour,
        autopilot: ComponentAddr,
    ) -> Self {
        Self {
            cfg: params.executive.clone(),
            stale_after_s: params.telemetry.stale_after_s,
            setpoint_period_s: 1.0 / params.control.setpoint_rate_hz,
            replan_period_s: params.planner.replan_period_s,
            on_recovery: params.monitor.on_recovery,
            wind_mean: WindMean::new(params.planner.wind_mean_time_constant_s),
            roughness: AirRoughness::new(roughness::TIME_CONSTANT_S),
            vertical_air: VerticalAir::new(),
            ground: GroundLink::new(params.executive.statustext_interval_s),
            flavour,
            autopilot,
            params,
            profile,
            sites,
            rally_points: Vec::new(),
            stage: Stage::Monitoring,
            authority: Authority::Idle,
            context: None,
            glide: None,
            mode: None,
            mode_name: String::new(),
            mode_before_takeover: None,
            next_job_id: 0,
            awaited_job: None,
            pending_job: None,
            last_replan_t_s: f64::NEG_INFINITY,
            last_named_value_t_s: f64::NEG_INFINITY,
            last_heading_cmd_t_s: f64::NEG_INFINITY,
            last_target: None,
            last_target_wall: None,
            last_clock_wall: None,
            last_t_s: 0.0,
            last_refusal: None,
            first_plan: None,
            decisions: None,
            stay_said: false,
            stats: ExecStats::default(),
            out: Vec::new(),
            notes: Vec::new(),
        }
    }

    pub fn stage(&self) -> Stage {
        self.stage
    }

    /// Planning or flying a glide (a failure being handled).
    pub fn in_glide(&self) -> bool {
        matches!(self.stage, Stage::Planning | Stage::Gliding)
    }

    pub fn phase(&self) -> Option<Phase> {
        self.glide.as_ref().map(LiveGlide::phase)
    }

    pub fn in_control(&self) -> bool {
        self.authority == Authority::InControl
    }

    /// The plan made at the failure, with its start state.
    pub fn first_plan(&self) -> Option<&PlanResult> {
        self.first_plan.as_ref()
    }

    pub fn glide(&self) -> Option<&LiveGlide> {
        self.glide.as_ref()
    }

    pub fn context(&self) -> Option<&Arc<GlideContext>> {
        self.context.as_ref()
    }

    pub fn status(&self) -> ExecStatus {
        let mut stats = self.stats;
        stats.statustext_sent = self.ground.sent;
        stats.statustext_dropped = self.ground.dropped;
        ExecStatus {
            stage: self.stage,
            phase: self.phase(),
            authority: format!("{:?}", self.authority),
            site: self.glide.as_ref().map(|g| g.site_name.clone()),
            margin_m: self.glide.as_ref().and_then(LiveGlide::margin_m),
            height_agl_m: self
                .glide
                .as_ref()
                .and_then(|g| g.last())
                .map(|l| l.0.height_agl_m),
            distance_to_go_m: self
                .glide
                .as_ref()
                .and_then(|g| g.last())
                .map(|l| l.0.distance_to_go_m),
            stats,
        }
    }

    /// Messages to send, in order.
    pub fn drain_messages(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.out)
    }

    /// Notes for the events file.
    pub fn drain_notes(&mut self) -> Vec<Note> {
        std::mem::take(&mut self.notes)
    }

    /// A plan the caller should run (inline or on another thread) and hand
    /// back to [`Executive::on_plan`].
    pub fn take_plan_job(&mut self) -> Option<PlanJob> {
        self.pending_job.take()
    }

    fn note(&mut self, kind: &'static str, v: serde_json::Value) {
        self.notes.push((kind, v));
    }

    /// A STATUSTEXT for the ground station ("MASC: " and `text`), paced
    /// with every other (the daemon's edge says the rally list loaded).
    pub fn say(&mut self, severity: MavSeverity, text: &str) {
        self.ground.say(severity, text);
    }

    fn queue_plan(
        &mut self,
        state_start: crate::model::GliderState,
        wind: [f64; 2],
        reason: PlanReason,
    ) {
        let Some(ctx) = self.context.clone() else {
            return;
        };
        self.next_job_id += 1;
        self.awaited_job = Some(self.next_job_id);
        self.last_replan_t_s = state_start.t_s;
        let current = self.glide.as_ref().map(|g| (g.site, g.pattern()));
        self.pending_job = Some(PlanJob {
            context: ctx,
            start: state_start,
            wind_ne_mps: wind,
            reason,
            current,
            id: self.next_job_id,
        });
    }

    // ----- engine health ------------------------------------------------

    /// A monitor transition, with the state it was declared on.
    pub fn on_engine(&mut self, tr: &Transition, state: &VehicleState) {
        match tr.to {
            Health::Failed if self.stage == Stage::Monitoring => self.start_planning(state),
            Health::Recovered => match self.on_recovery {
                RecoveryAction::HandBack => {
                    if self.in_glide() {
                        self.hand_back(HandBack::EngineRecovered, true);
                    }
                    self.reset_to_monitoring();
                }
                RecoveryAction::ContinueGlide => {
                    if self.stage == Stage::Gliding {
                        self.note("engine_recovered_continuing", json!({}));
                        self.say(MavSeverity::MAV_SEVERITY_NOTICE, "engine back, gliding on");
                    } else {
                        self.reset_to_monitoring();
                    }
                }
            },
            _ => {}
        }
    }

    /// Every clock frame feeds the autopilot's wind estimate to the mean and
    /// the reported airspeed to the roughness (repeated stamps change nothing).
    fn observe_air(&mut self, state: &VehicleState) {
        if let Some(w) = &state.wind {
            let v = w.value.vel_ned_mps;
            self.wind_mean.update([v.x, v.y], w.t_s);
        }
        if let Some(a) = &state.airspeed_mps {
            self.roughness.update(a.value, a.t_s);
        }
    }

    /// The wind to plan and guide with: the running mean of the autopilot's
    /// estimate, or its latest (calm without one).
    fn wind_ne_mps(&self, state: &VehicleState) -> [f64; 2] {
        self.wind_mean
            .mean_ne_mps()
            .unwrap_or_else(|| context::reported_wind_ne_mps(state))
    }

    fn reset_to_monitoring(&mut self) {
        if matches!(self.stage, Stage::Gliding) && self.authority != Authority::Idle {
            return;
        }
        self.decisions = None;
        self.stay_said = false;
        self.stage = Stage::Monitoring;
        self.authority = Authority::Idle;
        self.glide = None;
        self.context = None;
        self.awaited_job = None;
        self.pending_job = None;
    }

    fn start_planning(&mut self, state: &VehicleState) {
        self.say(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "ENGINE FAILURE, planning glide",
        );
        self.observe_air(state);
        let roughness_mps = state.t_s.and_then(|t| {
            self.roughness
                .sigma_mps_as_of(t - roughness::BEFORE_DECLARATION_S)
        });
        let fields = self.rally_fields(state);
        let sites = self.sites.as_ref().filter(|s| !s.sites.is_empty());
        if sites.is_none() && fields.is_empty() {
            tracing::error!(
                "engine failure but no landing sites are configured and no rally field is known: nothing to fly to"
            );
            self.stage = Stage::HandedBack;
            self.hand_back(HandBack::NoLandingSite, false);
            return;
        }
        let wind = self.wind_ne_mps(state);
        let Some(ctx) = GlideContext::new(
            &self.params,
            &self.profile,
            sites,
            &fields,
            wind,
            state,
            roughness_mps,
        ) else {
            tracing::error!("engine failure but no position: cannot plan");
            self.stage = Stage::HandedBack;
            self.hand_back(HandBack::NoLandingSite, false);
            return;
        };
        let Some(start) = ctx.glider_state(state, self.stale_after_s) else {
            tracing::error!("engine failure but the position or attitude is stale: cannot plan");
            self.stage = Stage::HandedBack;
            self.hand_back(HandBack::NoLandingSite, false);
            return;
        };
        self.context = Some(Arc::new(ctx));
        self.stage = Stage::Planning;
        self.queue_plan(start, wind, PlanReason::Failure);
    }

    /// The autopilot's rally list, as the next failure will plan over it
    /// (downloaded by the session, `link::mission`). A glide under way
    /// keeps the candidates it started with.
    pub fn set_rally_points(&mut self, points: Vec<RallyPoint>) {
        self.rally_points = points;
    }

    /// The rally points that make landing fields now (home's elevation as
    /// the state has it); each one refused is said once, with why.
    fn rally_fields(&mut self, state: &VehicleState) -> Vec<RallyField> {
        if self.rally_points.is_empty() {
            return Vec::new();
        }
        let Some(home_m) = context::home_amsl_m(state) else {
            tracing::warn!("rally points known but not home's elevation: they cannot be placed");
            return Vec::new();
        };
        let (fields, refused) =
            crate::rally::fields(&self.rally_points, home_m, &self.params.sites);
        for e in refused {
            tracing::warn!(error = %e, "rally point not used as a landing field");
            let note = json!({ "site": e.site(), "why": e.to_string() });
            self.notes.push(("rally_point_refused", note));
        }
        fields
    }

    // ----- plans --------------------------------------------------------

    /// A finished plan; results of superseded jobs are dropped.
    pub fn on_plan(&mut self, r: PlanResult, state: &VehicleState, now: Instant) {
        if self.awaited_job != Some(r.id) {
            return;
        }
        self.awaited_job = None;
        let sites_json: Vec<_> = r
            .plan
            .evaluations
            .iter()
            .map(|e| json!({ "site": e.site, "feasible": e.feasible, "landing_time_s": e.landing_time_s, "arrival_margin_m": e.arrival_margin_m, "reason": e.reason, "safe_probability": e.safe_probability, "sample_safe_share": e.sample_safe_share, "tailwind_kts": e.tailwind_kts, "crosswind_kts": e.crosswind_kts, "within_wind_limits": e.within_wind_limits }))
            .collect();
        match self.stage {
            Stage::Planning => {
                let Some((i, why)) = self.pick(&r.plan.evaluations, r.plan.chosen) else {
                    self.note(
                        "site_selected",
                        json!({ "site": null, "sites": sites_json, "compute_time_s": r.plan.compute_time_s }),
                    );
                    self.hand_back(HandBack::NoLandingSite, false);
                    return;
                };
                let e = &r.plan.evaluations[i];
                tracing::warn!(site = %e.site, landing_time_s = e.landing_time_s.unwrap_or(f64::NAN), feasible = e.feasible, "landing site selected");
                self.note(
                    "site_selected",
                    json!({
                        "site": e.site,
                        "feasible": e.feasible,
                        "safe_probability": e.safe_probability,
                        "sample_safe_share": e.sample_safe_share,
                        "why": why,
                        "predicted_landing_time_s": e.landing_time_s,
                        "predicted_touchdown_t_s": e.landing_time_s.map(|t| t + r.start.t_s),
                        "arrival_margin_m": e.arrival_margin_m,
                        "sites": sites_json,
                        "compute_time_s": r.plan.compute_time_s,
                        "air_roughness_mps": self.context.as_ref().and_then(|c| c.air_roughness_mps),
                        "sink_factor": self.context.as_ref().map(|c| c.setup.rough_air_sink_factor),
                    }),
                );
                let text = match (e.feasible, e.landing_time_s) {
                    (true, Some(t)) => format!("site {} in {:.0} s", e.site, t),
                    _ => format!("NO SITE FEASIBLE, best: {}", e.site),
                };
                let sev = if e.feasible {
                    MavSeverity::MAV_SEVERITY_WARNING
                } else {
                    MavSeverity::MAV_SEVERITY_CRITICAL
                };
                self.say(sev, &text);
                let (rules, verdicts) = self.decision_inputs(&r.plan.evaluations);
                self.decisions = Some(SiteDecisions::new(rules, &verdicts, i));
                self.begin_glide(i, &r, state, now);
                self.first_plan = Some(r);
            }
            Stage::Gliding => self.on_replan(r, sites_json),
            _ => {}
        }
    }

    /// The site to fly: the plan's choice, else the configured fallback,
    /// else the best margin. `None` only with no sites at all.
    fn pick(
        &self,
        evals: &[SiteEvaluation],
        chosen: Option<usize>,
    ) -> Option<(usize, &'static str)> {
        if !self.cfg.pin_site.is_empty() {
            if let Some(i) = evals.iter().position(|e| e.site == self.cfg.pin_site) {
                return Some((i, "pinned by executive.pin_site"));
            }
        }
        if let Some(i) = chosen {
            return Some((i, "best feasible"));
        }
        if !self.cfg.fallback_site.is_empty() {
            if let Some(i) = evals.iter().position(|e| e.site == self.cfg.fallback_site) {
                return Some((i, "none feasible: fallback site"));
            }
        }
        let min_margin = self.params.planner.arrival_margin_min_m;
        (0..evals.len())
            .min_by(|&a, &b| {
                miss_m(&evals[a], min_margin).total_cmp(&miss_m(&evals[b], min_margin))
            })
            .map(|i| (i, "none feasible: nearest miss"))
    }

    fn begin_glide(&mut self, i: usize, r: &PlanResult, state: &VehicleState, now: Instant) {
        let Some(ctx) = self.context.clone() else {
            return;
        };
        let e = &r.plan.evaluations[i];
        self.glide = Some(LiveGlide::new(&ctx.setup, i, e, &r.start));
        // The air of an earlier glide is not this one's.
        self.vertical_air = VerticalAir::new();
        self.stage = Stage::Gliding;
        self.note("phase", json!({ "phase": Phase::Cruise, "site": e.site }));
        if !self.cfg.take_control {
            tracing::warn!("executive.take_control is false: advising only, sending no commands");
            self.note("advisory_only", json!({}));
            return;
        }
        self.begin_takeover(state.t_s.unwrap_or(r.start.t_s), now);
    }

    fn begin_takeover(&mut self, t_s: f64, now: Instant) {
        self.mode_before_takeover = self.mode;
        if matches!(self.flavour, Flavour::Other(_)) {
            tracing::error!(flavour = ?self.flavour, "no known guided mode for this autopilot: not taking control");
            self.hand_back(HandBack::UnsupportedAutopilot, false);
            return;
        }
        if self.mode.is_some_and(|m| is_guided_mode(self.flavour, m)) {
            // Already in the guided mode (someone else's): ours now.
            self.took_control();
            return;
        }
        match self.flavour {
            // PX4 refuses OFFBOARD without setpoints already flowing.
            Flavour::Px4 => self.authority = Authority::Priming { since_t_s: t_s },
            _ => self.request_guided(1, now),
        }
    }

    fn request_guided(&mut self, attempt: u32, now: Instant) {
        if let Some(m) = set_guided_mode(self.flavour, self.autopilot, (attempt - 1).min(255) as u8)
        {
            self.out.push(m);
        }
        tracing::info!(attempt, "guided mode requested");
        self.note("takeover_requested", json!({ "attempt": attempt }));
        self.authority = Authority::Requesting {
            attempt,
            deadline: now + Duration::from_secs_f64(self.cfg.mode_confirm_timeout_s),
        };
    }

    fn took_control(&mut self) {
        self.authority = Authority::InControl;
        tracing::warn!(mode = %self.mode_name, "in control: guided mode confirmed by HEARTBEAT");
        self.note("takeover", json!({ "mode": self.mode_name }));
        let m = self.mode_name.clone();
        self.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("{m} confirmed, gliding"),
        );
    }

    /// The rule's parameters and every site's verdict, as `decision` reads them.
    fn decision_inputs(&self, evals: &[SiteEvaluation]) -> (DecisionRules, Vec<Verdict>) {
        let min_margin = self.params.planner.arrival_margin_min_m;
        let rules = DecisionRules {
            abandon_after_replans: self.cfg.abandon_after_replans,
            abandon_at_once_miss_m: self.cfg.abandon_at_once_miss_m,
            take_back_after_replans: self.cfg.take_back_after_replans,
            switch_to_after_replans: self.cfg.switch_to_after_replans,
            switch_probability_gain: self.cfg.switch_probability_gain,
            nearest_miss_hysteresis_m: SWITCH_HYSTERESIS_M,
        };
        let wind_rule = self.context.as_ref().map(|c| c.setup.runway_wind);
        let verdicts = evals
            .iter()
            .map(|e| Verdict {
                feasible: e.feasible,
                miss_m: miss_m(e, min_margin),
                reason: e.reason.clone(),
                safe_probability: e.safe_probability,
                on_probability: matches!(
                    e.infeasible,
                    Some(crate::planner::Infeasible::NotRobust { .. })
                ),
                beyond_wind_limits: wind_rule
                    .and_then(|w| w.beyond_limits(e.tailwind_kts, e.crosswind_kts)),
                on_crab: matches!(
                    e.infeasible,
                    Some(crate::planner::Infeasible::CrosswindTooStrong { .. })
                ),
                crosswind_kts: e.crosswind_kts,
            })
            .collect();
        (rules, verdicts)
    }

    fn on_replan(&mut self, r: PlanResult, sites_json: Vec<serde_json::Value>) {
        self.stats.replans += 1;
        let Some(glide) = self.glide.as_ref() else {
            return;
        };
        let cur = glide.site;
        let phase = glide.phase();
        let loiter = glide.loiter_state(r.start.height_m);
        let Some(e_cur) = r.plan.evaluations.get(cur) else {
            return;
        };
        // A pinned site is flown to the end, whatever the re-plan says.
        let committed = phase >= Phase::Approach || !self.cfg.pin_site.is_empty();
        let decision = if committed {
            Decision::Stay { why: None }
        } else {
            let (rules, verdicts) = self.decision_inputs(&r.plan.evaluations);
            let names: Vec<String> = r.plan.evaluations.iter().map(|e| e.site.clone()).collect();
            let fallback = (!self.cfg.fallback_site.is_empty())
                .then(|| names.iter().position(|n| *n == self.cfg.fallback_site))
                .flatten();
            let ctx = self.context.clone();
            let evals = &r.plan.evaluations;
            let best = |allowed: &dyn Fn(usize) -> bool| {
                ctx.as_ref()
                    .and_then(|c| crate::planner::rank(&c.setup, evals, &c.candidates, allowed))
            };
            let decisions = self
                .decisions
                .get_or_insert_with(|| SiteDecisions::new(rules, &verdicts, cur));
            decisions.on_replan(cur, &verdicts, &names, loiter, best, fallback)
        };
        let switched_to = match &decision {
            Decision::Switch { to, .. } => Some(*to),
            Decision::Stay { .. } => None,
        };
        self.note(
            "replanned",
            json!({
                "reason": r.reason,
                "site": e_cur.site,
                "feasible": e_cur.feasible,
                "why_not": e_cur.reason,
                "arrival_margin_m": e_cur.arrival_margin_m,
                "predicted_landing_time_s": e_cur.landing_time_s,
                "downwind_trim_m": e_cur.downwind_trim_m,
                "committed": committed,
                "switch_to": switched_to.map(|i| r.plan.evaluations[i].site.clone()),
                "decision": match &decision {
                    Decision::Stay { why } => why.clone(),
                    Decision::Switch { why, .. } => Some(why.clone()),
                },
                "sites": sites_json,
                "compute_time_s": r.plan.compute_time_s,
            }),
        );
        match decision {
            Decision::Switch {
                to,
                why,
                taken_back,
            } => {
                let Some(ctx) = self.context.clone() else {
                    return;
                };
                let e = &r.plan.evaluations[to];
                tracing::warn!(from = %e_cur.site, to = %e.site, why = %why, "switching landing site");
                self.stats.site_switches += 1;
                self.note(
                    "site_switched",
                    json!({ "from": e_cur.site, "to": e.site, "why": why, "taken_back": taken_back, "feasible": e.feasible, "predicted_landing_time_s": e.landing_time_s }),
                );
                let text = match &e_cur.infeasible {
                    Some(v) => format!("switch to {}: {}", e.site, v),
                    None => format!("switch to {}", e.site),
                };
                self.say(MavSeverity::MAV_SEVERITY_WARNING, &text);
                self.stay_said = false;
                self.glide = Some(LiveGlide::new(&ctx.setup, to, e, &r.start));
                self.note("phase", json!({ "phase": Phase::Cruise, "site": e.site }));
            }
            Decision::Stay { why } => {
                // Staying: the re-plan flew this very pattern and says how long
                // the downwind leg must be to touch down at the aimed point.
                if let Some(g) = self.glide.as_mut() {
                    g.set_downwind_trim(e_cur.downwind_trim_m);
                }
                // Said once each time the verdict turns against the site
                // flown, not every re-plan (the events have them all).
                match why {
                    Some(w) if !self.stay_said => {
                        self.stay_said = true;
                        self.say(MavSeverity::MAV_SEVERITY_NOTICE, &w);
                    }
                    None => self.stay_said = false,
                    Some(_) => {}
                }
            }
        }
    }

    // ----- the autopilot's mode ---------------------------------------

    /// A HEARTBEAT from the autopilot (its mode as decoded).
    pub fn on_heartbeat(&mut self, custom_mode: u32, mode_name: &str) {
        let prev = self.mode.replace(custom_mode);
        self.mode_name = mode_name.to_string();
        let guided = is_guided_mode(self.flavour, custom_mode);
        match self.authority {
            Authority::Idle => {}
            Authority::Priming { .. } | Authority::Requesting { .. } => {
                if guided {
                    self.took_control();
                } else if prev.is_some_and(|p| p != custom_mode)
                    && Some(custom_mode) != self.mode_before_takeover
                {
                    // A mode nobody here asked for, while we were asking:
                    // the pilot (or the autopilot's failsafe) decided.
                    self.hand_back(
                        HandBack::ModeChanged {
                            mode: mode_name.to_string(),
                        },
                        false,
                    );
                }
            }
            Authority::InControl => {
                if !guided {
                    self.hand_back(
                        HandBack::ModeChanged {
                            mode: mode_name.to_string(),
                        },
                        false,
                    );
                }
            }
            Authority::Suspended {
                why,
                was_requesting,
                ..
            } => {
                if guided {
                    self.authority = Authority::Suspended {
                        why,
                        heard_since: true,
                        was_requesting,
                    };
                } else if was_requesting && Some(custom_mode) == self.mode_before_takeover {
                    // Never confirmed, still in the old mode: ask again once
                    // the link is usable (the next fresh telemetry resumes).
                    self.authority = Authority::Suspended {
                        why,
                        heard_since: true,
                        was_requesting,
                    };
                } else {
                    self.hand_back(
                        HandBack::ModeChanged {
                            mode: mode_name.to_string(),
                        },
                        false,
                    );
                }
            }
        }
    }

    /// A COMMAND_ACK addressed to us.
    pub fn on_ack(&mut self, ack: &COMMAND_ACK_DATA, now: Instant) {
        match ack.command {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let Authority::Requesting { attempt, .. } = self.authority else {
                    return;
                };
                match ack.result {
                    MavResult::MAV_RESULT_ACCEPTED | MavResult::MAV_RESULT_IN_PROGRESS => {
                        // Accepted is not done: only HEARTBEAT confirms a mode.
                        tracing::debug!("guided mode accepted; awaiting HEARTBEAT");
                    }
                    other => {
                        let result = format!("{other:?}");
                        tracing::error!(attempt, result = %result, "autopilot refused the guided mode");
                        self.note(
                            "takeover_refused",
                            json!({ "attempt": attempt, "result": result }),
                        );
                        self.say(
                            MavSeverity::MAV_SEVERITY_ERROR,
                            &format!("mode refused: {}", short_result(other)),
                        );
                        self.last_refusal = Some(result);
                        // Retry after a short pause (PX4 may just need more setpoints).
                        self.authority = Authority::Requesting {
                            attempt,
                            deadline: now
                                + Duration::from_secs(1)
                                    .min(Duration::from_secs_f64(self.cfg.mode_confirm_timeout_s)),
                        };
                    }
                }
            }
            MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING
                if ack.result != MavResult::MAV_RESULT_ACCEPTED =>
            {
                self.stats.heading_refused += 1;
                if self.stats.heading_refused == 1 {
                    tracing::warn!(result = ?ack.result, "autopilot refused MAV_CMD_GUIDED_CHANGE_HEADING (the attitude stream still flies)");
                    self.note(
                        "heading_command_refused",
                        json!({ "result": format!("{:?}", ack.result) }),
                    );
                }
            }
            _ => {}
        }
    }

    // ----- link ---------------------------------------------------------

    pub fn on_link_lost(&mut self) {
        self.suspend(Suspension::LinkLost);
    }

    fn suspend(&mut self, why: Suspension) {
        let was_requesting = match self.authority {
            Authority::InControl => false,
            Authority::Priming { .. } | Authority::Requesting { .. } => true,
            Authority::Suspended {
                why: Suspension::TelemetryStale,
                was_requesting,
                ..
            } if why == Suspension::LinkLost => {
                // A lost link is the stronger condition: resuming then needs
                // a fresh HEARTBEAT as well as fresh telemetry.
                self.authority = Authority::Suspended {
                    why,
                    heard_since: false,
                    was_requesting,
                };
                self.note("commanding_suspended", json!({ "why": why }));
                return;
            }
            // Already suspended (for this or the stronger reason).
            Authority::Suspended { .. } | Authority::Idle => return,
        };
        tracing::warn!(why = ?why, "commanding suspended; the autopilot's own failsafe flies");
        self.note("commanding_suspended", json!({ "why": why }));
        self.authority = Authority::Suspended {
            why,
            heard_since: false,
            was_requesting,
        };
    }

    fn resume(&mut self, t_s: f64, now: Instant) {
        let Authority::Suspended {
            why,
            heard_since,
            was_requesting,
        } = self.authority
        else {
            return;
        };
        if why == Suspension::LinkLost && !heard_since {
            return;
        }
        let guided = self.mode.is_some_and(|m| is_guided_mode(self.flavour, m));
        tracing::info!(why = ?why, "telemetry fresh again; commanding resumes");
        self.note("commanding_resumed", json!({ "after": why }));
        if guided {
            self.authority = Authority::InControl;
        } else if was_requesting {
            self.begin_takeover(t_s, now);
        }
    }

    // ----- the control step -----------------------------------------

    /// Fresh attitude or position telemetry (a clock frame): one control step.
    pub fn on_clock(&mut self, state: &VehicleState, now: Instant) {
        self.observe_air(state);
        if self.stage != Stage::Gliding {
            return;
        }
        let (Some(ctx), Some(t_s)) = (self.context.clone(), state.t_s) else {
            return;
        };
        self.last_t_s = t_s;
        if let Some(h) = self.rc_override(state) {
            self.hand_back(h, false);
            return;
        }
        let Some(s) = ctx.glider_state(state, self.stale_after_s) else {
            self.suspend(Suspension::TelemetryStale);
            return;
        };
        self.last_clock_wall = Some(now);
        if matches!(self.authority, Authority::Suspended { .. }) {
            self.resume(t_s, now);
        }
        let wind = self.wind_ne_mps(state);
        self.vertical_air.update(&s, &ctx.setup.glider);
        let Some(glide) = self.glide.as_mut() else {
            return;
        };
        if glide.last().is_some()
            && glide.since_last_step_s(t_s) < STEP_PERIOD_TOLERANCE * self.setpoint_period_s
        {
            return;
        }
        // What the estimate cannot tell from the gusts is not relied on:
        // only sinking beyond the air's roughness (its 1 s airspeed change,
        // `roughness`) counts.
        let vertical_air_mps = self.vertical_air.mps();
        let band_mps = self.roughness.sigma_mps().unwrap_or(0.0);
        glide.set_sinking_air(
            self.params.guidance.measured_sink_frac
                * (-vertical_air_mps.unwrap_or(0.0) - band_mps).max(0.0),
        );
        let Some(step) = glide.step(&ctx.setup, &s, wind) else {
            return;
        };
        let site = glide.site_name.clone();
        if let Some((_, to)) = step.phase_change {
            tracing::info!(phase = to.name(), site = %site, height_agl_m = step.guidance.height_agl_m, vertical_air_mps, "phase");
            self.note(
                "phase",
                json!({ "phase": to, "site": site, "height_agl_m": step.guidance.height_agl_m, "vertical_air_mps": vertical_air_mps }),
            );
            self.say(
                MavSeverity::MAV_SEVERITY_NOTICE,
                &format!("{} to {}", to.name(), site),
            );
            if to < Phase::Flare && self.awaited_job.is_none() {
                self.queue_plan(s, wind, PlanReason::PhaseChange);
            }
        }
        if let Some(mark) = step.approach_mark {
            let g = &step.guidance;
            tracing::debug!(leg = mark.name(), site = %site, height_agl_m = g.height_agl_m, energy_above_path_m = ?g.energy_above_path_m, "approach leg");
            self.note(
                "approach_leg",
                json!({
                    "leg": mark.name(),
                    "site": site,
                    "height_agl_m": g.height_agl_m,
                    "distance_to_go_m": g.distance_to_go_m,
                    "energy_above_path_m": g.energy_above_path_m,
                    "vertical_air_mps": vertical_air_mps,
                }),
            );
        }
        // Landed: on the ground by our height or by the autopilot's word.
        let on_ground = state
            .fresh(&state.landed_state, 2.0)
            .is_some_and(|l| *l == LandedState::OnGround);
        let touchdown = self.glide.as_mut().and_then(|g| {
            g.touchdown(
                t_s,
                step.guidance.height_agl_m,
                self.cfg.landed_height_m,
                on_ground,
                s.airspeed_mps,
                ctx.setup.glider.touchdown_airspeed_mps,
            )
        });
        if let Some(td) = touchdown {
            if td.called_now {
                self.note_landed(&s, step.guidance.height_agl_m);
            }
            if td.rolled_out {
                self.stop_landed();
                return;
            }
            // Until then the flare's targets go on (`glide::ROLLOUT_HOLD_S`):
            // wheels called down can be lifted again.
        }
        if self.authority.streams() {
            self.send_target(step.target, s.heading_rad, t_s, now);
            if self.flavour == Flavour::ArduPilot
                && self.authority == Authority::InControl
                && t_s - self.last_heading_cmd_t_s >= self.cfg.heading_command_period_s
            {
                self.last_heading_cmd_t_s = t_s;
                let lat_accel = G_MPS2 * ctx.setup.glider.bank_max_rad.tan();
                self.out.push(change_course(
                    self.autopilot,
                    step.guidance.course_sp_rad,
                    lat_accel,
                ));
                self.stats.heading_commands += 1;
            }
        }
        if let Authority::Priming { since_t_s } = self.authority {
            if t_s - since_t_s >= self.cfg.prime_setpoints_s {
                self.request_guided(1, now);
            }
        }
        if t_s - self.last_named_value_t_s >= self.cfg.named_value_period_s {
            self.last_named_value_t_s = t_s;
            let ms = (t_s * 1000.0) as u32;
            // No margin is known before the first plan's continuation:
            // say nothing rather than a NaN a ground station would plot.
            if let Some(margin) = self.glide.as_ref().and_then(LiveGlide::margin_m) {
                self.out.push(named_value("MASC_MRG", margin, ms));
            }
            self.out.push(named_value(
                "MASC_PHS",
                phase_number(step.guidance.phase),
                ms,
            ));
            self.out
                .push(named_value("MASC_DTG", step.guidance.distance_to_go_m, ms));
        }
        if step.guidance.phase < Phase::Approach
            && self.awaited_job.is_none()
            && t_s - self.last_replan_t_s >= self.replan_period_s
        {
            self.queue_plan(s, wind, PlanReason::Periodic);
        }
    }

    fn send_target(&mut self, target: AttitudeTarget, heading_rad: f64, t_s: f64, now: Instant) {
        let ms = (t_s * 1000.0).max(0.0) as u32;
        self.out.push(attitude_target(
            self.flavour,
            self.autopilot,
            ms,
            target.roll_sp_rad,
            target.pitch_sp_rad,
            heading_rad,
        ));
        if self.authority == Authority::InControl {
            if let Some(prev) = self.last_target_wall {
                let gap = now.duration_since(prev).as_secs_f64();
                self.stats.max_target_gap_s = self.stats.max_target_gap_s.max(gap);
            }
        }
        self.stats.targets_sent += 1;
        self.last_target = Some((target, heading_rad));
        self.last_target_wall = Some(now);
    }

    fn rc_override(&self, state: &VehicleState) -> Option<HandBack> {
        let ch = self.cfg.rc_override_channel;
        if ch == 0
            || !matches!(
                self.authority,
                Authority::InControl | Authority::Requesting { .. } | Authority::Priming { .. }
            )
        {
            return None;
        }
        let rc = state.fresh(&state.rc_inputs_us, 2.0)?;
        let pwm = rc[usize::from(ch - 1)];
        (pwm != 0 && f64::from(pwm) >= self.cfg.rc_override_pwm_us).then_some(
            HandBack::RcOverride {
                channel: ch,
                pwm_us: pwm,
            },
        )
    }

    /// The touchdown called: said once, in the events and to the ground.
    fn note_landed(&mut self, s: &crate::model::GliderState, agl_m: f64) {
        let site = self.glide.as_ref().map(|g| g.site_name.clone());
        tracing::warn!(site = ?site, "landed");
        self.note(
            "landed",
            json!({ "site": site, "height_agl_m": agl_m, "airspeed_mps": s.airspeed_mps, "sink_mps": -s.climb_mps, "max_target_gap_s": self.stats.max_target_gap_s }),
        );
        self.say(MavSeverity::MAV_SEVERITY_NOTICE, "landed");
    }

    /// The landing is over: stop commanding for good.
    fn stop_landed(&mut self) {
        self.stage = Stage::Landed;
        self.authority = Authority::Idle;
        self.awaited_job = None;
        self.pending_job = None;
    }

    /// Wall-clock housekeeping: mode-change retries, the stream-gap guard,
    /// stale-telemetry suspension, STATUSTEXT pacing.
    pub fn on_tick(&mut self, now: Instant) {
        let stale = Duration::from_secs_f64(self.stale_after_s.max(0.2));
        if let Authority::Requesting { attempt, deadline } = self.authority {
            if now >= deadline {
                if attempt >= self.cfg.takeover_attempts {
                    let last = self.last_refusal.clone();
                    self.hand_back(
                        HandBack::TakeoverRefused {
                            attempts: attempt,
                            last_result: last,
                        },
                        false,
                    );
                } else {
                    self.request_guided(attempt + 1, now);
                }
            }
        }
        if self.authority.streams() {
            let telemetry_fresh = self
                .last_clock_wall
                .is_some_and(|t| now.duration_since(t) <= stale);
            if !telemetry_fresh {
                if self.last_clock_wall.is_some() {
                    self.suspend(Suspension::TelemetryStale);
                }
            } else if let (Some(prev), Some((target, heading))) =
                (self.last_target_wall, self.last_target)
            {
                // Telemetry arrives but too slowly to clock the stream: hold
                // the last target so the gap never nears the timeout.
                if now.duration_since(prev).as_secs_f64() >= self.cfg.stream_gap_max_s {
                    self.stats.targets_resent_by_guard += 1;
                    let t = self.last_t_s;
                    self.send_target(target, heading, t, now);
                }
            }
        }
    }

    /// The next STATUSTEXT, if its turn has come (called after every input).
    pub fn poll_ground(&mut self, now: Instant) {
        if let Some(m) = self.ground.poll(now) {
            self.out.push(m);
        }
    }

    /// Stop commanding for good. `clean`: ask for the mode flown before
    /// the takeover (shutdown, engine back), when configured.
    pub fn hand_back(&mut self, why: HandBack, clean: bool) {
        if self.stage == Stage::Gliding
            && self
                .glide
                .as_ref()
                .is_some_and(|g| g.touchdown_t_s().is_some())
        {
            // On the ground and said so, holding the flare through the
            // rollout: whatever ends the hold (the daemon stopping, a
            // reboot, a pilot) ends a landed flight. No mode is restored on
            // the runway.
            tracing::info!(why = ?why, "rollout hold ended");
            self.note("rollout_ended", json!({ "reason": why }));
            self.stop_landed();
            return;
        }
        let was = self.authority;
        self.authority = Authority::Idle;
        let mut restored = None;
        if clean && self.cfg.restore_mode_on_hand_back && was != Authority::Idle {
            if let (Some(before), Some(now_mode)) = (self.mode_before_takeover, self.mode) {
                if !is_guided_mode(self.flavour, before) && is_guided_mode(self.flavour, now_mode) {
                    if let Some(m) = set_mode(self.flavour, self.autopilot, before, 0) {
                        self.out.push(m);
                        restored = Some(before);
                    }
                }
            }
        }
        if !matches!(self.stage, Stage::Landed) {
            self.stage = Stage::HandedBack;
        }
        self.awaited_job = None;
        self.pending_job = None;
        tracing::warn!(why = ?why, restored_mode = ?restored, "handed back");
        self.note(
            "handed_back",
            json!({ "reason": why, "was_commanding": was != Authority::Idle, "restored_mode": restored, "max_target_gap_s": self.stats.max_target_gap_s }),
        );
        let text = format!("handed back: {}", why.short());
        self.say(MavSeverity::MAV_SEVERITY_WARNING, &text);
    }

    /// The daemon is stopping: a clean hand-back if commanding.
    pub fn shutdown(&mut self) {
        if self.authority != Authority::Idle {
            self.hand_back(HandBack::Shutdown, true);
        }
    }
}

/// How far a site is from feasible, in metres: 0 when feasible; a thin
/// margin costs what it lacks; landing short, overshooting or missing the
/// centreline costs the whole margin plus the miss; a violated envelope or
/// a glide that never ends is never the best choice.
fn miss_m(e: &SiteEvaluation, min_margin_m: f64) -> f64 {
    use crate::planner::Infeasible as I;
    match &e.infeasible {
        None => 0.0,
        Some(I::MarginTooSmall { margin_m, min_m }) => (min_m - margin_m).max(0.0),
        Some(I::LandsShort { by_m }) | Some(I::OvershootsRunway { by_m }) => min_margin_m + by_m,
        Some(I::CannotAlign { cross_m }) => min_margin_m + cross_m.abs(),
        // A crabbed touchdown is survivable: ranked like a thin margin.
        Some(I::CrosswindTooStrong { crab_deg }) => crab_deg.abs(),
        // Lands in the estimate, not in every sample around it.
        Some(I::NotRobust {
            safe_probability, ..
        }) => min_margin_m * (1.0 - safe_probability),
        Some(I::EnvelopeViolated { .. }) | Some(I::Timeout { .. }) => f64::INFINITY,
    }
}

fn phase_number(p: Phase) -> f64 {
    match p {
        Phase::Cruise => 1.0,
        Phase::Loiter => 2.0,
        Phase::Approach => 3.0,
        Phase::Flare => 4.0,
    }
}

fn short_result(r: MavResult) -> &'static str {
    match r {
        MavResult::MAV_RESULT_DENIED => "DENIED",
        MavResult::MAV_RESULT_FAILED => "FAILED",
        MavResult::MAV_RESULT_UNSUPPORTED => "UNSUPPORTED",
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => "TEMP REJECTED",
        _ => "other",
    }
}
