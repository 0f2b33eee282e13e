//! Whether a re-plan changes the site being flown: a pure rule over the
//! re-plans' verdicts, so a choice holds unless the evidence against it
//! does.
//!
//! Why: on JSBSim in Milspec turbulence (200 cases of a seed never flown
//! before), 51 of the 125 cases with a feasible site switched at least once
//! — mostly on the wind-sample fraction or the crab verdict flipping around
//! its threshold between two re-plans 5 s apart — and they landed safely
//! half as often as those that did not; 21 left a feasible site for a
//! "nearest miss". A pilot does not change fields on one gust. So:
//!
//! - the site flown is left only on a *persistent* verdict: infeasible in
//!   [`DecisionRules::abandon_after_replans`] re-plans running, or at once
//!   when it misses by [`DecisionRules::abandon_at_once_miss_m`] or more (a
//!   verdict no gust flips: lands short by hundreds of metres, leaves the
//!   envelope);
//! - a site loitered over is kept while the height it has over what its
//!   approach needs exceeds a lap's loss (the loiter itself absorbs the
//!   error: the approach begins when the height is right);
//! - a site left before may be taken back once it has been feasible in
//!   [`DecisionRules::take_back_after_replans`] re-plans running;
//! - a site is switched to only when it is clearly better, not on the
//!   same noise: feasible in [`DecisionRules::switch_to_after_replans`]
//!   re-plans running, and, when the flown site is infeasible on its
//!   estimated probability of a safe landing alone, with one at least
//!   [`DecisionRules::switch_probability_gain`] above it (a decisive
//!   verdict waives both, and a left site's take-back run: any site feasible
//!   now beats the miss). A nominal verdict (a thin margin, the crab) is
//!   not weighed against probabilities: on the built-in plant those
//!   switches landed; and against a flown site refused on its crab at
//!   touchdown, only with [`CRAB_SWITCH_CROSSWIND_GAIN_KTS`] less
//!   crosswind (its reciprocal has the same crab), unless the switch takes
//!   the glide from beyond the wind limits to within them, and never from
//!   within them to beyond them. Why: on JSBSim (seed 21
//!   and 22, development) the switches that remained after the persistence
//!   rule were mostly pairs of sites whose verdicts flickered in turn —
//!   "lands safely in only 38 % of the wind samples" against a threshold of
//!   50 %, an estimate from 8 samples (steps of 12.5 points, a standard
//!   error of 18 at one half), or ±11° of crab on a runway and on its
//!   reverse, which have the same crosswind — up to six switches in one
//!   glide, and the cases that switched landed safely 56–76 % of the time
//!   against 86–90 % for those that did not;
//! - a site flown feasible but beyond the profile's wind limits (taken
//!   when no runway within them was feasible, or the wind has moved since)
//!   is left for one within them once that has been feasible the re-plans
//!   running a switch needs (a site left before: the take-back's): its own
//!   verdict never turns against it, so without this rule it was flown to
//!   a downwind landing with the reciprocal feasible;
//! - on a soft verdict, a site beyond the wind limits is not switched to
//!   while one within them is feasible and clearly better but for its
//!   run: the glide waits for that one (a decisive verdict takes any
//!   site feasible now);
//! - a site that has been feasible while flown is never given up for a
//!   nearest miss unless its own verdict is decisive (the miss above): a
//!   soft verdict (a thin margin, a share of the wind samples, the crab) on
//!   the nominal landing beats a site that does not land even nominally.

/// The rule's parameters (`[executive]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionRules {
    pub abandon_after_replans: u32,
    pub abandon_at_once_miss_m: f64,
    pub take_back_after_replans: u32,
    /// Any other site is switched to once feasible this many re-plans
    /// running (a site left before: the larger of this and
    /// `take_back_after_replans`).
    pub switch_to_after_replans: u32,
    /// ... and, against a flown site infeasible on its estimated probability
    /// of a safe landing alone, only with one at least this much higher
    /// (when both have one), 0–1.
    pub switch_probability_gain: f64,
    /// With no site feasible, another infeasible one is taken only if it
    /// misses by this much less, m.
    pub nearest_miss_hysteresis_m: f64,
}

/// What the rule needs of one site's latest evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub feasible: bool,
    /// How far from feasible, m (0 when feasible; see `executive::miss_m`).
    pub miss_m: f64,
    /// Why not feasible, for the messages.
    pub reason: Option<String>,
    /// The estimated probability of a safe landing, when the planner has one.
    pub safe_probability: Option<f64>,
    /// Infeasible on that probability alone: the nominal landing meets
    /// every criterion.
    pub on_probability: bool,
    /// The runway's ground wind beyond the profile's limits, said (`None`
    /// within them).
    pub beyond_wind_limits: Option<String>,
    /// Refused on the crab at touchdown (the crosswind): the nominal
    /// flight lands on the runway, within its usable part and width, and
    /// crabs beyond the limit (the criteria judged after it, the arrival
    /// margin and the probability, are not reached).
    pub on_crab: bool,
    /// The runway's crosswind, kt (unsigned; NaN: not known).
    pub crosswind_kts: f64,
}

impl Verdict {
    /// The runway's ground wind within the profile's limits.
    pub fn within_wind_limits(&self) -> bool {
        self.beyond_wind_limits.is_none()
    }

    /// Feasible, and within the wind limits.
    fn feasible_within_wind_limits(&self) -> bool {
        self.feasible && self.within_wind_limits()
    }
}

/// Against a flown site refused on its crab at touchdown, a site is
/// switched to only with this much less crosswind, kt (unless the switch
/// takes the glide from beyond the wind limits to within them). Why: the crab is
/// the crosswind's (about 0.66° a knot at touchdown, JSBSim campaigns), the
/// same on a runway and on its reciprocal; the fast-time touchdowns put
/// it on either side of the 10° limit from one re-plan to the next, and
/// the glide went back and forth between the two ends of one strip, one
/// of them with 20 kt of tailwind (built-in seed 131, case 162: three
/// switches, landed downwind at 17 kt). Two knots less is 1.3° less crab.
pub const CRAB_SWITCH_CROSSWIND_GAIN_KTS: f64 = 2.0;

/// The loiter over the site flown, when the aircraft is in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoiterState {
    /// Height above what the approach from the loiter needs, m.
    pub surplus_m: f64,
    /// Height one lap of the circle costs, m.
    pub lap_loss_m: f64,
}

/// The outcome of one re-plan.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Keep the site flown; `why` when its verdict is against it.
    Stay { why: Option<String> },
    Switch {
        to: usize,
        why: String,
        /// `to` was left earlier in this glide.
        taken_back: bool,
    },
}

#[derive(Debug, Clone, Copy, Default)]
struct Track {
    feasible_run: u32,
    infeasible_run: u32,
    abandoned: bool,
    /// Feasible at least once while it was the site flown.
    feasible_while_flown: bool,
}

/// The verdict history of every site of one glide.
#[derive(Debug, Clone)]
pub struct SiteDecisions {
    rules: DecisionRules,
    tracks: Vec<Track>,
}

impl SiteDecisions {
    /// The first plan's verdicts and the site it chose to fly.
    pub fn new(rules: DecisionRules, verdicts: &[Verdict], flown: usize) -> Self {
        let mut d = Self {
            rules,
            tracks: vec![Track::default(); verdicts.len()],
        };
        d.observe(verdicts);
        if let Some(t) = d.tracks.get_mut(flown) {
            t.feasible_while_flown = verdicts[flown].feasible;
        }
        d
    }

    fn observe(&mut self, verdicts: &[Verdict]) {
        if self.tracks.len() < verdicts.len() {
            self.tracks.resize(verdicts.len(), Track::default());
        }
        for (t, v) in self.tracks.iter_mut().zip(verdicts) {
            if v.feasible {
                t.feasible_run += 1;
                t.infeasible_run = 0;
            } else {
                t.infeasible_run += 1;
                t.feasible_run = 0;
            }
        }
    }

    /// Whether site `i` has been left in this glide.
    pub fn abandoned(&self, i: usize) -> bool {
        self.tracks.get(i).is_some_and(|t| t.abandoned)
    }

    /// One re-plan while flying site `flown` (not yet committed to it).
    /// `best_feasible(allowed)` is the planner's ranking over the feasible
    /// sites `allowed` admits; `fallback` the configured fallback site.
    pub fn on_replan(
        &mut self,
        flown: usize,
        verdicts: &[Verdict],
        names: &[String],
        loiter: Option<LoiterState>,
        best_feasible: impl Fn(&dyn Fn(usize) -> bool) -> Option<usize>,
        fallback: Option<usize>,
    ) -> Decision {
        self.observe(verdicts);
        let Some(v) = verdicts.get(flown) else {
            return Decision::Stay { why: None };
        };
        let name = |i: usize| names.get(i).map_or("?", String::as_str);
        if v.feasible {
            self.tracks[flown].feasible_while_flown = true;
            if let Some(wind) = &v.beyond_wind_limits {
                return self.within_wind_limits_instead(
                    flown,
                    wind,
                    verdicts,
                    names,
                    best_feasible,
                );
            }
            return Decision::Stay { why: None };
        }
        let reason = v.reason.clone().unwrap_or_default();
        let run = self.tracks[flown].infeasible_run;
        let decisive = v.miss_m >= self.rules.abandon_at_once_miss_m;
        if let Some(l) = loiter.filter(|l| l.surplus_m > l.lap_loss_m && !decisive) {
            return Decision::Stay {
                why: Some(format!(
                    "keeping {}: {reason}, but loitering with {:.0} m to spare (a lap costs {:.0} m)",
                    name(flown),
                    l.surplus_m,
                    l.lap_loss_m
                )),
            };
        }
        if !decisive && run < self.rules.abandon_after_replans {
            return Decision::Stay {
                why: Some(format!(
                    "keeping {}: {reason} ({run} of {} re-plans)",
                    name(flown),
                    self.rules.abandon_after_replans
                )),
            };
        }
        let persistence = if decisive {
            "decisive".to_string()
        } else {
            format!("{run} re-plans running")
        };
        let tracks = &self.tracks;
        let feasible_other = |i: usize| i != flown && verdicts.get(i).is_some_and(|v| v.feasible);
        // Clearly better: robustly feasible, more likely to land safely by
        // the gain, and with less crosswind when the crab is the trouble.
        // A decisive verdict against the flown site waives all three, and
        // the take-back's run too: any site feasible now beats a
        // miss of hundreds of metres (JSBSim seed 101 case 51, flown both
        // ways: taken back after one feasible re-plan it landed; made to
        // wait for three, it went off the runways).
        let better_verdict =
            |i: usize| self.gain_met(&verdicts[i], v) && Self::less_crosswind(&verdicts[i], v);
        let clearly_better = |i: usize| {
            tracks.get(i).is_some_and(|t| {
                decisive || (t.feasible_run >= self.runs_needed(t) && better_verdict(i))
            })
        };
        // While a site within the wind limits is feasible and will be
        // clearly better once robust, one beyond them is not switched to on
        // a soft verdict: the glide waits for that one (a decisive verdict
        // takes any site feasible now, the ranking preferring those within
        // the limits). Why: JSBSim seed 131, case 76, twice: site3 left on
        // its crab for site4's reverse end, 20 kt of tailwind, itself left
        // 5 s later for site4 within the limits, feasible then three
        // re-plans running.
        let within = |i: usize| verdicts[i].within_wind_limits();
        let awaited = |i: usize| feasible_other(i) && within(i) && better_verdict(i);
        let awaiting = (0..verdicts.len()).find(|&i| awaited(i));
        let wind_ok = |i: usize| decisive || awaiting.is_none() || within(i);
        let eligible = |i: usize| feasible_other(i) && clearly_better(i) && wind_ok(i);
        if let Some(to) = best_feasible(&eligible).filter(|&i| eligible(i)) {
            let taken_back = self.tracks[to].abandoned;
            let how = if taken_back {
                format!(
                    "{} taken back, feasible {} re-plans running",
                    name(to),
                    self.tracks[to].feasible_run
                )
            } else {
                format!("{} best feasible", name(to))
            };
            return self.switch(
                flown,
                to,
                format!("{}: {reason} ({persistence}); {how}", name(flown)),
                taken_back,
            );
        }
        // Another site is feasible, but not yet clearly better: the flown
        // one is kept, not traded for a nearest miss. The message names the
        // site waited for, and one beyond the limits it holds back.
        let other = awaiting.or_else(|| (0..verdicts.len()).find(|&i| feasible_other(i)));
        if let Some(other) = other {
            let held_back = (0..verdicts.len())
                .find(|&i| feasible_other(i) && clearly_better(i) && !wind_ok(i))
                .map(|i| format!("; {} beyond the wind limits", name(i)))
                .unwrap_or_default();
            return Decision::Stay {
                why: Some(format!(
                    "keeping {}: {reason} ({persistence}); {} feasible, not clearly better ({}){held_back}",
                    name(flown),
                    name(other),
                    self.not_better_why(other, v, verdicts)
                )),
            };
        }
        // No other site is feasible. A site that landed while flown keeps
        // its nominal landing unless its own verdict is decisive.
        if self.tracks[flown].feasible_while_flown && !decisive {
            return Decision::Stay {
                why: Some(format!(
                    "keeping {}: {reason}; no other site feasible",
                    name(flown)
                )),
            };
        }
        let nearest = fallback
            .filter(|&j| j != flown && j < verdicts.len())
            .or_else(|| {
                (0..verdicts.len())
                    .filter(|&j| j != flown && !self.abandoned(j))
                    .min_by(|&a, &b| verdicts[a].miss_m.total_cmp(&verdicts[b].miss_m))
            });
        match nearest {
            Some(j) if verdicts[j].miss_m < v.miss_m - self.rules.nearest_miss_hysteresis_m => {
                let what = if Some(j) == fallback {
                    "fallback site"
                } else {
                    "nearest miss"
                };
                self.switch(
                    flown,
                    j,
                    format!(
                        "{}: {reason} ({persistence}); none feasible: {what} {}",
                        name(flown),
                        name(j)
                    ),
                    false,
                )
            }
            _ => Decision::Stay {
                why: Some(format!(
                    "no site feasible; staying on {}: {reason}",
                    name(flown)
                )),
            },
        }
    }

    /// The flown site is feasible but beyond the wind limits (taken when no
    /// runway within them was, or the wind has moved since): left for one
    /// within them once that has been feasible the re-plans running a
    /// switch needs. Why: a pilot does not land downwind when the
    /// reciprocal is there; the choice at the failure may have had no
    /// other, but the wind estimate and the height change on the way down
    /// (built-in seed 111, case 149: a runway within the limits feasible on
    /// 34 re-plans while one with a tailwind beyond them was flown to the
    /// end, because the flown site's verdict never turned).
    fn within_wind_limits_instead(
        &mut self,
        flown: usize,
        wind: &str,
        verdicts: &[Verdict],
        names: &[String],
        best_feasible: impl Fn(&dyn Fn(usize) -> bool) -> Option<usize>,
    ) -> Decision {
        let tracks = &self.tracks;
        let eligible = |i: usize| {
            i != flown
                && verdicts
                    .get(i)
                    .is_some_and(Verdict::feasible_within_wind_limits)
                && tracks
                    .get(i)
                    .is_some_and(|t| t.feasible_run >= self.runs_needed(t))
        };
        let name = |i: usize| names.get(i).map_or("?", String::as_str);
        let Some(to) = best_feasible(&eligible).filter(|&i| eligible(i)) else {
            // One within the limits feasible, not yet robustly: said.
            let waiting = (0..verdicts.len())
                .find(|&i| i != flown && verdicts[i].feasible_within_wind_limits());
            return Decision::Stay {
                why: waiting.map(|i| {
                    let t = self.tracks.get(i).copied().unwrap_or_default();
                    format!(
                        "keeping {}: {wind}; {} within the wind limits, feasible {} of {} re-plans running",
                        name(flown),
                        name(i),
                        t.feasible_run,
                        self.runs_needed(&t)
                    )
                }),
            };
        };
        let taken_back = self.tracks[to].abandoned;
        let why = format!(
            "{}: {wind}; {} within the wind limits{}, feasible {} re-plans running",
            name(flown),
            name(to),
            if taken_back { ", taken back" } else { "" },
            self.tracks[to].feasible_run
        );
        self.switch(flown, to, why, taken_back)
    }

    /// Whether `to` is more likely to land safely than `flown` by the gain,
    /// when that is what `flown` fails on (its probability alone); else
    /// there is nothing to weigh.
    fn gain_met(&self, to: &Verdict, flown: &Verdict) -> bool {
        match (to.safe_probability, flown.safe_probability) {
            (Some(p_to), Some(p_flown)) if flown.on_probability => {
                p_to >= p_flown + self.rules.switch_probability_gain
            }
            _ => true,
        }
    }

    /// Whether `to` has clearly less crosswind than `flown`, when that is
    /// what `flown` fails on (its crab; see
    /// [`CRAB_SWITCH_CROSSWIND_GAIN_KTS`]); else there is nothing to weigh.
    /// A crosswind not known is not less. From beyond the wind limits to
    /// within them the limits are the reason, whatever the crab (the
    /// reciprocal of a downwind end); from within them to beyond them,
    /// never: the crab at touchdown is a precision criterion (the heading
    /// error the autopilot cannot take out through roll and pitch), the
    /// wind limits the profile's. Why: built-in seed 151, case 20 (20 %
    /// turbulence): a runway within the limits refused on 10–11° of crab
    /// was left twice for another with 11–13 kt of tailwind, taken back in
    /// between, and the glide landed downwind at 11.8 kt.
    fn less_crosswind(to: &Verdict, flown: &Verdict) -> bool {
        if !flown.on_crab {
            return true;
        }
        match (flown.within_wind_limits(), to.within_wind_limits()) {
            (false, true) => true,
            (true, false) => false,
            _ => to.crosswind_kts <= flown.crosswind_kts - CRAB_SWITCH_CROSSWIND_GAIN_KTS,
        }
    }

    /// Why feasible site `other` is not switched to, for the messages.
    fn not_better_why(&self, other: usize, flown: &Verdict, verdicts: &[Verdict]) -> String {
        let to = &verdicts[other];
        match (to.safe_probability, flown.safe_probability) {
            (Some(p_to), Some(p_flown)) if !self.gain_met(to, flown) => format!(
                "a safe landing {:.0} % against {:.0} %",
                100.0 * p_to,
                100.0 * p_flown
            ),
            _ if !Self::less_crosswind(to, flown) && !to.within_wind_limits() => format!(
                "{}: a crab is not left for it",
                to.beyond_wind_limits
                    .as_deref()
                    .unwrap_or("beyond the wind limits")
            ),
            _ if !Self::less_crosswind(to, flown) => format!(
                "not {CRAB_SWITCH_CROSSWIND_GAIN_KTS} kt less crosswind: {:.1} kt against {:.1} kt",
                to.crosswind_kts, flown.crosswind_kts
            ),
            _ => {
                let t = self.tracks.get(other).copied().unwrap_or_default();
                format!(
                    "feasible {} of {} re-plans running",
                    t.feasible_run,
                    self.runs_needed(&t)
                )
            }
        }
    }

    /// Feasible re-plans running a site needs to be switched to (a site left
    /// before: the take-back's, if longer).
    fn runs_needed(&self, t: &Track) -> u32 {
        if t.abandoned {
            self.rules
                .take_back_after_replans
                .max(self.rules.switch_to_after_replans)
        } else {
            self.rules.switch_to_after_replans
        }
    }

    fn switch(&mut self, from: usize, to: usize, why: String, taken_back: bool) -> Decision {
        self.tracks[from].abandoned = true;
        let t = &mut self.tracks[to];
        t.abandoned = false;
        t.feasible_while_flown = t.feasible_run > 0;
        Decision::Switch {
            to,
            why,
            taken_back,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULES: DecisionRules = DecisionRules {
        abandon_after_replans: 3,
        abandon_at_once_miss_m: 300.0,
        take_back_after_replans: 3,
        switch_to_after_replans: 1,
        switch_probability_gain: 0.0,
        nearest_miss_hysteresis_m: 20.0,
    };

    fn ok() -> Verdict {
        Verdict {
            feasible: true,
            miss_m: 0.0,
            reason: None,
            safe_probability: None,
            on_probability: false,
            beyond_wind_limits: None,
            on_crab: false,
            crosswind_kts: 0.0,
        }
    }

    fn no(miss_m: f64, reason: &str) -> Verdict {
        Verdict {
            feasible: false,
            miss_m,
            reason: Some(reason.into()),
            safe_probability: None,
            on_probability: false,
            beyond_wind_limits: None,
            on_crab: false,
            crosswind_kts: 0.0,
        }
    }

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("S{i}")).collect()
    }

    /// The planner's ranking stand-in: the lowest index allowed and feasible.
    fn first(verdicts: &[Verdict]) -> impl Fn(&dyn Fn(usize) -> bool) -> Option<usize> + '_ {
        move |allowed| (0..verdicts.len()).find(|&i| verdicts[i].feasible && allowed(i))
    }

    fn replan(d: &mut SiteDecisions, flown: usize, v: &[Verdict]) -> Decision {
        d.on_replan(flown, v, &names(v.len()), None, first(v), None)
    }

    #[test]
    fn a_verdict_flickering_around_its_threshold_does_not_switch() {
        // Given site 1 flown, feasible at the failure, and site 0 feasible
        // throughout (ranked first),
        let start = [ok(), ok()];
        let mut d = SiteDecisions::new(RULES, &start, 1);
        // when site 1's wind-sample share flips below and above its threshold
        // on alternate re-plans for a minute,
        let soft = no(20.0, "lands in only 38 % of the wind samples");
        for k in 0..12 {
            let v = if k % 2 == 0 {
                [ok(), soft.clone()]
            } else {
                [ok(), ok()]
            };
            // then it is kept every time, saying why when the verdict is against it.
            match replan(&mut d, 1, &v) {
                Decision::Stay { why } => assert_eq!(why.is_some(), k % 2 == 0),
                other => panic!("re-plan {k}: {other:?}"),
            }
        }
        // But infeasible three re-plans running, it is left for site 0.
        for _ in 0..2 {
            assert!(matches!(
                replan(&mut d, 1, &[ok(), soft.clone()]),
                Decision::Stay { .. }
            ));
        }
        match replan(&mut d, 1, &[ok(), soft.clone()]) {
            Decision::Switch { to, why, .. } => {
                assert_eq!(to, 0);
                assert!(why.contains("3 re-plans running"), "{why}");
                assert!(why.contains("38 %"), "{why}");
            }
            other => panic!("{other:?}"),
        }
    }

    /// [`RULES`] with a clearly-better rule: two re-plans running, and a
    /// gain of 0.2 (the tests' probabilities are raw shares of 8 samples).
    const CLEARLY_BETTER: DecisionRules = DecisionRules {
        switch_to_after_replans: 2,
        switch_probability_gain: 0.2,
        ..RULES
    };

    fn with_p(mut v: Verdict, p: f64) -> Verdict {
        v.safe_probability = Some(p);
        v
    }

    #[test]
    fn a_site_feasible_only_now_and_then_is_not_switched_to() {
        // Given site 1 flown and infeasible for good (a thin margin), and
        // site 0 feasible only on every other re-plan,
        let thin = no(10.0, "arrival margin 40 m below the minimum 50 m");
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[thin.clone(), ok()], 1);
        // when it flickers for a minute,
        for k in 0..12 {
            let other = if k % 2 == 0 { ok() } else { thin.clone() };
            // then site 1 is kept, and its reason said,
            match replan(&mut d, 1, &[other, thin.clone()]) {
                Decision::Stay { why } => assert!(why.is_some(), "re-plan {k}"),
                other => panic!("re-plan {k}: {other:?}"),
            }
        }
        // and once site 0 has been feasible two re-plans running, it is taken.
        assert!(matches!(
            replan(&mut d, 1, &[ok(), thin.clone()]),
            Decision::Stay { .. }
        ));
        assert!(matches!(
            replan(&mut d, 1, &[ok(), thin.clone()]),
            Decision::Switch { to: 0, .. }
        ));
    }

    #[test]
    fn a_site_no_more_likely_to_land_safely_is_not_switched_to() {
        // Given site 1 flown with 3 of 8 wind samples landing safely (below
        // the threshold for re-plan after re-plan), and site 0 feasible
        // with 4 of 8,
        let soft = Verdict {
            on_probability: true,
            ..with_p(
                no(31.0, "lands safely in only 38 % of the wind samples"),
                0.375,
            )
        };
        let half = with_p(ok(), 0.5);
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[half.clone(), soft.clone()], 1);
        // when the re-plans go on saying so,
        for k in 0..6 {
            // then site 1 is kept, the message naming both estimates: one
            // sample more is no evidence of a better site;
            match replan(&mut d, 1, &[half.clone(), soft.clone()]) {
                Decision::Stay { why: Some(why) } => {
                    assert!(k == 0 || why.contains("50 % against 38 %"), "{why}")
                }
                other => panic!("re-plan {k}: {other:?}"),
            }
        }
        // but a site with 5 of 8 (0.625, the gain 0.2 above) is taken,
        // (site 0 feasible all along: at once)
        let better = with_p(ok(), 0.625);
        match replan(&mut d, 1, &[better, soft.clone()]) {
            Decision::Switch { to: 0, why, .. } => assert!(why.contains("38 %"), "{why}"),
            other => panic!("{other:?}"),
        }
        // A nominal verdict (the crab) is not weighed against probabilities:
        // a robustly feasible site less likely to land is taken.
        let crab = Verdict {
            on_crab: true,
            crosswind_kts: 12.0,
            ..with_p(no(11.0, "crosswind: +11° of crab at touchdown"), 0.875)
        };
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[half.clone(), crab.clone()], 1);
        let _ = replan(&mut d, 1, &[half.clone(), crab.clone()]);
        assert!(matches!(
            replan(&mut d, 1, &[half.clone(), crab]),
            Decision::Switch { to: 0, .. }
        ));
        // And a decisive verdict leaves at once for any feasible site, even
        // one feasible for the first time and less likely to land.
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[soft.clone(), with_p(ok(), 0.9)], 1);
        let short = with_p(no(850.0, "lands short by 800 m"), 0.9);
        match replan(&mut d, 1, &[half, short]) {
            Decision::Switch { to: 0, why, .. } => assert!(why.contains("decisive"), "{why}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_crab_verdict_is_not_left_for_a_runway_with_the_same_crosswind() {
        // Given site 1 flown into the wind, infeasible on its crab alone in
        // 12 kt of crosswind, and site 0, its reciprocal (the same 12 kt
        // across, and a tailwind), feasible on every re-plan (its
        // fast-time touchdown crabbed just under the limit),
        let crab = Verdict {
            on_crab: true,
            crosswind_kts: 12.0,
            ..no(10.3, "crosswind: +10° of crab at touchdown")
        };
        let reciprocal = Verdict {
            crosswind_kts: 12.0,
            ..ok()
        };
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[reciprocal.clone(), crab.clone()], 1);
        // when the re-plans go on saying so,
        for k in 0..6 {
            // then site 1 is kept, and the message says why: the switch
            // would not change the crab;
            match replan(&mut d, 1, &[reciprocal.clone(), crab.clone()]) {
                Decision::Stay { why: Some(why) } => assert!(
                    k < 2 || why.contains("not 2 kt less crosswind: 12.0 kt against 12.0 kt"),
                    "re-plan {k}: {why}"
                ),
                other => panic!("re-plan {k}: {other:?}"),
            }
        }
        // nor one with 1.5 kt less;
        let little_less = Verdict {
            crosswind_kts: 10.5,
            ..ok()
        };
        match replan(&mut d, 1, &[little_less, crab.clone()]) {
            Decision::Stay { why: Some(why) } => {
                assert!(why.contains("10.5 kt against 12.0 kt"), "{why}")
            }
            other => panic!("{other:?}"),
        }
        // but a runway with 2 kt less crosswind is switched to;
        let less = Verdict {
            crosswind_kts: 10.0,
            ..ok()
        };
        match replan(&mut d, 1, &[less, crab.clone()]) {
            Decision::Switch { to: 0, why, .. } => {
                assert!(why.contains("S0 best feasible"), "{why}")
            }
            other => panic!("{other:?}"),
        }
        // and a downwind end beyond the limits, refused on its crab, is
        // left for its reciprocal within them, the same crosswind or not.
        let downwind_crab = Verdict {
            beyond_wind_limits: Some("tailwind 20.0 kt beyond the 10 kt limit".into()),
            ..crab.clone()
        };
        let mut d = SiteDecisions::new(
            CLEARLY_BETTER,
            &[reciprocal.clone(), downwind_crab.clone()],
            1,
        );
        let _ = replan(&mut d, 1, &[reciprocal.clone(), downwind_crab.clone()]);
        assert!(matches!(
            replan(&mut d, 1, &[reciprocal.clone(), downwind_crab]),
            Decision::Switch { to: 0, .. }
        ));
        // and a runway within the limits refused on its crab is not left
        // for one beyond them, however much less crosswind it has (built-in
        // seed 151, case 20);
        let downwind = Verdict {
            crosswind_kts: 2.0,
            beyond_wind_limits: Some("tailwind 11.4 kt beyond the 10 kt limit".into()),
            ..ok()
        };
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[downwind.clone(), crab.clone()], 1);
        for k in 0..6 {
            match replan(&mut d, 1, &[downwind.clone(), crab.clone()]) {
                Decision::Stay { why: Some(why) } => assert!(
                    k < 2
                        || why.contains(
                            "tailwind 11.4 kt beyond the 10 kt limit: a crab is not left for it"
                        ),
                    "re-plan {k}: {why}"
                ),
                other => panic!("{other:?}"),
            }
        }
        // and a verdict on anything else than the crab (here the margin)
        // leaves for the reciprocal as before.
        let thin = Verdict {
            crosswind_kts: 12.0,
            ..no(4.0, "arrival margin 46 m below the minimum 50 m")
        };
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[reciprocal.clone(), thin.clone()], 1);
        let _ = replan(&mut d, 1, &[reciprocal.clone(), thin.clone()]);
        assert!(matches!(
            replan(&mut d, 1, &[reciprocal, thin]),
            Decision::Switch { to: 0, .. }
        ));
    }

    #[test]
    fn a_runway_beyond_the_wind_limits_is_not_switched_to_while_one_within_them_is_feasible() {
        // Given site 1 flown, within the wind limits, refused on a thin
        // margin; site 0 feasible all along but with a tailwind beyond the
        // limit (ranked first); site 2 within the limits, infeasible at the
        // failure,
        let thin = no(5.0, "arrival margin 45 m below the minimum 50 m");
        let downwind = Verdict {
            beyond_wind_limits: Some("tailwind 20.2 kt beyond the 10 kt limit".into()),
            ..ok()
        };
        let short = no(60.0, "lands short by 10 m");
        let start = [downwind.clone(), thin.clone(), short.clone()];
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &start, 1);
        let _ = replan(&mut d, 1, &start);
        // when site 2 turns feasible as site 1's verdict persists, site 0
        // is not taken: the glide waits for site 2, and says so;
        let now = [downwind.clone(), thin.clone(), ok()];
        match replan(&mut d, 1, &now) {
            Decision::Stay { why: Some(why) } => assert!(
                why.contains(
                    "S2 feasible, not clearly better (feasible 1 of 2 re-plans running); \
                     S0 beyond the wind limits"
                ),
                "{why}"
            ),
            other => panic!("{other:?}"),
        }
        // then, feasible two re-plans running, site 2 is taken.
        assert!(matches!(
            replan(&mut d, 1, &now),
            Decision::Switch { to: 2, .. }
        ));
        // With no site within the limits feasible, site 0 is taken as before;
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &start, 1);
        let _ = replan(&mut d, 1, &start);
        assert!(matches!(
            replan(&mut d, 1, &start),
            Decision::Switch { to: 0, .. }
        ));
        // and a decisive verdict takes a site feasible now at once: the
        // ranking's first, here the one beyond the limits (the planner's
        // ranking puts those within them first).
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &start, 1);
        let gone = [downwind.clone(), no(900.0, "lands short by 850 m"), ok()];
        assert!(matches!(
            replan(&mut d, 1, &gone),
            Decision::Switch { to: 0, .. }
        ));
    }

    #[test]
    fn a_runway_beyond_the_wind_limits_gives_way_to_one_within_them_once_robust() {
        // Given site 1 flown, feasible with a 14 kt tailwind, taken because
        // site 0 (its reciprocal, into the wind) was not feasible then,
        let downwind = Verdict {
            beyond_wind_limits: Some("tailwind 14 kt beyond the 10 kt limit".into()),
            ..ok()
        };
        let short = no(60.0, "lands short by 10 m");
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[short.clone(), downwind.clone()], 1);
        // when site 0 turns feasible on alternate re-plans (the wind
        // estimate settling), site 1 is kept: no flip on one re-plan, and
        // the message says what it waits for;
        for k in 0..6 {
            let v0 = if k % 2 == 0 { ok() } else { short.clone() };
            match replan(&mut d, 1, &[v0, downwind.clone()]) {
                Decision::Stay { why: None } if k % 2 == 1 => {}
                Decision::Stay { why: Some(w) } if k % 2 == 0 => {
                    assert!(w.contains("feasible 1 of 2 re-plans running"), "{w}")
                }
                other => panic!("re-plan {k}: {other:?}"),
            }
        }
        // then feasible two re-plans running, site 0 is taken, and the
        // message says why.
        assert!(matches!(
            replan(&mut d, 1, &[ok(), downwind.clone()]),
            Decision::Stay { .. }
        ));
        match replan(&mut d, 1, &[ok(), downwind.clone()]) {
            Decision::Switch {
                to: 0,
                why,
                taken_back: false,
            } => {
                assert!(why.contains("tailwind 14 kt"), "{why}");
                assert!(
                    why.contains("S0 within the wind limits, feasible 2 re-plans running"),
                    "{why}"
                );
            }
            other => panic!("{other:?}"),
        }
        // Site 0 left in turn (persistently short), site 1 flown again beyond
        // the limits: site 0 is taken back only after the take-back's three
        // re-plans running, and the message says so.
        for _ in 0..2 {
            let r = replan(&mut d, 0, &[short.clone(), downwind.clone()]);
            assert!(matches!(r, Decision::Stay { .. }), "{r:?}");
        }
        let r = replan(&mut d, 0, &[short.clone(), downwind.clone()]);
        assert!(matches!(r, Decision::Switch { to: 1, .. }), "{r:?}");
        for _ in 0..2 {
            let r = replan(&mut d, 1, &[ok(), downwind.clone()]);
            assert!(matches!(r, Decision::Stay { .. }), "{r:?}");
        }
        match replan(&mut d, 1, &[ok(), downwind.clone()]) {
            Decision::Switch {
                to: 0,
                why,
                taken_back: true,
            } => assert!(
                why.contains("taken back, feasible 3 re-plans running"),
                "{why}"
            ),
            other => panic!("{other:?}"),
        }
        // A runway as far beyond the limits is no reason to leave one.
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[downwind.clone(), downwind.clone()], 1);
        for _ in 0..4 {
            let r = replan(&mut d, 1, &[downwind.clone(), downwind.clone()]);
            assert_eq!(r, Decision::Stay { why: None });
        }
    }

    #[test]
    fn a_decisive_verdict_leaves_at_once() {
        let mut d = SiteDecisions::new(RULES, &[ok(), ok()], 1);
        match replan(&mut d, 1, &[ok(), no(850.0, "lands short by 800 m")]) {
            Decision::Switch { to: 0, why, .. } => assert!(why.contains("decisive"), "{why}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_decisive_verdict_takes_back_a_site_feasible_now() {
        // Given site 0 left for site 1 on a decisive verdict,
        let short = no(850.0, "lands short by 800 m");
        let mut d = SiteDecisions::new(CLEARLY_BETTER, &[ok(), ok()], 0);
        assert!(matches!(
            replan(&mut d, 0, &[short.clone(), ok()]),
            Decision::Switch { to: 1, .. }
        ));
        // when site 1 turns decisive too and site 0 is feasible again for
        // one re-plan, then site 0 is taken back at once: a site that lands
        // now beats a miss of hundreds of metres.
        match replan(&mut d, 1, &[ok(), short.clone()]) {
            Decision::Switch {
                to: 0,
                taken_back,
                why,
            } => assert!(taken_back && why.contains("decisive"), "{why}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_site_loitered_over_with_surplus_is_kept() {
        // Given site 1 flown and loitered over with 300 m more than its
        // approach needs, a lap costing 120 m,
        let mut d = SiteDecisions::new(RULES, &[ok(), ok()], 1);
        let loiter = LoiterState {
            surplus_m: 300.0,
            lap_loss_m: 120.0,
        };
        let v = [ok(), no(31.0, "lands in only 38 % of the wind samples")];
        // when every re-plan finds it not robust,
        for _ in 0..10 {
            let r = d.on_replan(1, &v, &names(2), Some(loiter), first(&v), None);
            // then it is kept, and the message says why.
            match r {
                Decision::Stay { why: Some(w) } => assert!(w.contains("loitering"), "{w}"),
                other => panic!("{other:?}"),
            }
        }
        // Down to less than a lap's surplus, the persistent verdict counts.
        let low = LoiterState {
            surplus_m: 80.0,
            ..loiter
        };
        let r = d.on_replan(1, &v, &names(2), Some(low), first(&v), None);
        assert!(matches!(r, Decision::Switch { to: 0, .. }), "{r:?}");
    }

    #[test]
    fn an_abandoned_site_robustly_feasible_again_is_taken_back() {
        // Given site 0 left for site 2 after three re-plans landing short,
        let mut d = SiteDecisions::new(RULES, &[ok(), ok(), ok()], 0);
        let short = no(120.0, "lands short by 70 m");
        let thin = no(30.0, "arrival margin 20 m below the minimum 50 m");
        let long = no(500.0, "lands 450 m too far along the runway");
        for _ in 0..2 {
            replan(&mut d, 0, &[short.clone(), long.clone(), ok()]);
        }
        let r = replan(&mut d, 0, &[short.clone(), long.clone(), ok()]);
        assert!(matches!(r, Decision::Switch { to: 2, .. }), "{r:?}");
        assert!(d.abandoned(0));
        // when site 0 is feasible again (the wind backed) while site 2 turns
        // thin: for two re-plans site 2 is kept (its verdict is not yet
        // persistent, and site 0 not yet robust),
        for _ in 0..2 {
            let v = [ok(), long.clone(), thin.clone()];
            assert!(matches!(replan(&mut d, 2, &v), Decision::Stay { .. }));
        }
        // then on the third, site 2 persistently thin and site 0 feasible
        // three re-plans running, site 0 is taken back.
        let v = [ok(), long.clone(), thin.clone()];
        match replan(&mut d, 2, &v) {
            Decision::Switch {
                to: 0,
                taken_back: true,
                why,
            } => assert!(why.contains("taken back"), "{why}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_nearest_miss_never_replaces_a_site_that_landed_while_flown() {
        // Given site 0 flown, feasible at the failure, the only site,
        // besides site 1 which never lands,
        let mut d = SiteDecisions::new(RULES, &[ok(), no(60.0, "short")], 0);
        // when site 0 turns persistently not robust (soft) and site 1 misses
        // by less,
        let v = [
            no(40.0, "lands in only 20 % of the wind samples"),
            no(10.0, "thin"),
        ];
        for _ in 0..6 {
            // then site 0 is kept.
            match replan(&mut d, 0, &v) {
                Decision::Stay { why: Some(w) } => assert!(!w.is_empty()),
                other => panic!("{other:?}"),
            }
        }
        // A decisive verdict on site 0 does give it up for the nearest miss.
        let v = [no(2050.0, "lands short by 2000 m"), no(10.0, "thin")];
        match replan(&mut d, 0, &v) {
            Decision::Switch { to: 1, why, .. } => assert!(why.contains("nearest miss"), "{why}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_nearest_miss_flown_gives_way_to_a_clearly_nearer_one_only() {
        // Flying site 0, a nearest miss from the start (none feasible).
        let mut d = SiteDecisions::new(RULES, &[no(100.0, "short"), no(110.0, "short")], 0);
        for _ in 0..3 {
            let r = replan(&mut d, 0, &[no(100.0, "short"), no(90.0, "short")]);
            assert!(matches!(r, Decision::Stay { .. }), "{r:?}");
        }
        let r = replan(&mut d, 0, &[no(100.0, "short"), no(60.0, "short")]);
        assert!(matches!(r, Decision::Switch { to: 1, .. }), "{r:?}");
    }
}
