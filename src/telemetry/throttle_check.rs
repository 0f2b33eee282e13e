//! Does the configured throttle servo carry the throttle? Behind PX4 the
//! throttle is on another output than ArduPlane's SERVO3, and a servo that
//! reads a steady 1500 µs as "50 %" whatever the lever gave 538 false engine
//! failures in the no-failure campaign before the PX4 profile read
//! VFR_HUD.throttle instead. So both are watched: when the autopilot's own
//! throttle (VFR_HUD.throttle) moves a lot over a window while the servo does
//! not move at all, the servo is not the throttle — the monitor then uses
//! VFR_HUD.throttle, and the operator is told which parameter to fix. Pure:
//! time is passed in.

use std::collections::VecDeque;

/// The window both are compared over, s.
pub const WINDOW_S: f64 = 10.0;
/// VFR_HUD.throttle must have moved by at least this (0–1) within the window…
pub const HUD_MOVED_FRAC: f64 = 0.25;
/// … while the servo moved by no more than this: a real throttle servo
/// follows a quarter of travel with a quarter of its range.
pub const SERVO_STILL_FRAC: f64 = 0.02;
/// Samples of each needed in the window before anything is judged.
pub const MIN_SAMPLES: usize = 10;

/// What was found, once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mismatch {
    /// How far VFR_HUD.throttle moved within the window, 0–1.
    pub hud_range_frac: f64,
    /// How far the servo moved, 0–1 of its PWM range.
    pub servo_range_frac: f64,
}

#[derive(Debug, Default)]
pub struct ThrottleCheck {
    hud: VecDeque<(f64, f64)>,
    servo: VecDeque<(f64, f64)>,
    found: Option<Mismatch>,
}

fn range(v: &VecDeque<(f64, f64)>) -> f64 {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, x)| {
            (lo.min(*x), hi.max(*x))
        });
    hi - lo
}

fn keep_window(v: &mut VecDeque<(f64, f64)>, t_s: f64) {
    while v.front().is_some_and(|(t, _)| t_s - t > WINDOW_S) {
        v.pop_front();
    }
}

impl ThrottleCheck {
    /// The servo has been found not to carry the throttle (then and ever
    /// after: a servo that stood still through a quarter of throttle travel
    /// is on the wrong channel).
    #[must_use]
    pub fn servo_disowned(&self) -> Option<Mismatch> {
        self.found
    }

    /// VFR_HUD.throttle at `t_s`; returns the mismatch the moment it is found.
    pub fn on_hud(&mut self, t_s: f64, frac: f64) -> Option<Mismatch> {
        self.hud.push_back((t_s, frac));
        self.judge(t_s)
    }

    /// The configured servo's throttle reading at `t_s`.
    pub fn on_servo(&mut self, t_s: f64, frac: f64) -> Option<Mismatch> {
        self.servo.push_back((t_s, frac));
        self.judge(t_s)
    }

    /// Trims both windows to `t_s` (the other one may not have had a
    /// sample for a while) and compares them.
    fn judge(&mut self, t_s: f64) -> Option<Mismatch> {
        keep_window(&mut self.servo, t_s);
        keep_window(&mut self.hud, t_s);
        if self.found.is_some() {
            return None;
        }
        if self.hud.len() < MIN_SAMPLES || self.servo.len() < MIN_SAMPLES {
            return None;
        }
        let m = Mismatch {
            hud_range_frac: range(&self.hud),
            servo_range_frac: range(&self.servo),
        };
        (m.hud_range_frac >= HUD_MOVED_FRAC && m.servo_range_frac <= SERVO_STILL_FRAC).then(|| {
            self.found = Some(m);
            m
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// VFR_HUD and servo at 10 Hz for `secs`, from functions of time.
    fn feed(
        c: &mut ThrottleCheck,
        secs: f64,
        hud: impl Fn(f64) -> f64,
        servo: impl Fn(f64) -> f64,
    ) -> Option<(f64, Mismatch)> {
        let mut t = 0.0;
        while t < secs {
            if let Some(m) = c.on_hud(t, hud(t)).or(c.on_servo(t, servo(t))) {
                return Some((t, m));
            }
            t += 0.1;
        }
        None
    }

    #[test]
    fn a_servo_that_stands_still_while_the_throttle_moves_is_disowned() {
        // Given PX4's steady 1500 µs on servo 3 (50 %) while TECS moves the
        // throttle 0.6 → 1.0 over 4 s,
        let mut c = ThrottleCheck::default();
        let found = feed(&mut c, 20.0, |t| (0.6 + 0.1 * t).min(1.0), |_| 0.5);
        // then it is found within the move, once.
        let (t, m) = found.expect("mismatch found");
        assert!(t < 4.0, "found at {t} s");
        assert!(m.hud_range_frac >= HUD_MOVED_FRAC && m.servo_range_frac == 0.0);
        assert!(c.servo_disowned().is_some());
        assert_eq!(c.on_hud(30.0, 0.1), None, "said once");
    }

    #[test]
    fn a_servo_that_follows_the_throttle_or_a_steady_throttle_is_left_alone() {
        let mut c = ThrottleCheck::default();
        let swing = |t: f64| 0.5 + 0.4 * (t / 3.0).sin();
        assert_eq!(feed(&mut c, 60.0, swing, swing), None, "follows");
        let mut c = ThrottleCheck::default();
        assert_eq!(feed(&mut c, 60.0, |_| 0.75, |_| 0.5), None, "nothing moved");
        // A servo with a different scale (PWM range not what the profile
        // says) still moves: not disowned.
        let mut c = ThrottleCheck::default();
        assert_eq!(feed(&mut c, 60.0, swing, |t| 0.3 * swing(t)), None);
    }
}
