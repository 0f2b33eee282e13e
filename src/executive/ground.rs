//! What the people on the ground are told: STATUSTEXT, rate-limited so a
//! burst (failure, site, takeover within a second) reaches a slow telemetry
//! radio one line at a time and nothing important is lost.

use std::collections::VecDeque;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavSeverity;
use tokio::time::Instant;

use crate::link::commands::statustext;
use crate::link::MavMessage;

/// Lines waiting beyond this are dropped, least severe first.
const QUEUE_MAX: usize = 8;

#[derive(Debug)]
pub struct GroundLink {
    interval: Duration,
    queue: VecDeque<(MavSeverity, String)>,
    last_sent: Option<Instant>,
    pub dropped: u64,
    pub sent: u64,
}

impl GroundLink {
    pub fn new(interval_s: f64) -> Self {
        Self {
            interval: Duration::from_secs_f64(interval_s),
            queue: VecDeque::new(),
            last_sent: None,
            dropped: 0,
            sent: 0,
        }
    }

    /// Queues a line ("MASC: " is prefixed; the whole is cut to 50 bytes).
    pub fn say(&mut self, severity: MavSeverity, text: &str) {
        if self.queue.len() >= QUEUE_MAX {
            // Severity numbers grow as importance falls (EMERGENCY 0 … DEBUG 7).
            let least = self
                .queue
                .iter()
                .enumerate()
                .max_by_key(|(i, (s, _))| (*s as u32, usize::MAX - i))
                .map(|(i, _)| i);
            if let Some(i) = least {
                self.queue.remove(i);
                self.dropped += 1;
            }
        }
        self.queue.push_back((severity, format!("MASC: {text}")));
    }

    /// The next line if the rate limit allows one now.
    pub fn poll(&mut self, now: Instant) -> Option<MavMessage> {
        if self
            .last_sent
            .is_some_and(|t| now.duration_since(t) < self.interval)
        {
            return None;
        }
        let (severity, text) = self.queue.pop_front()?;
        self.last_sent = Some(now);
        self.sent += 1;
        Some(statustext(severity, &text))
    }

    pub fn pending(&self) -> usize {
        self.queue.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_per_interval_and_the_least_severe_dropped_first() {
        // Given a 1 s interval and a burst of ten lines,
        let mut g = GroundLink::new(1.0);
        let t0 = Instant::now();
        g.say(MavSeverity::MAV_SEVERITY_CRITICAL, "engine failure");
        for i in 0..9 {
            g.say(MavSeverity::MAV_SEVERITY_INFO, &format!("info {i}"));
        }
        // then the queue kept the critical line and dropped two infos,
        assert_eq!((g.pending(), g.dropped), (8, 2));
        // and lines leave one per second, the critical one first.
        let MavMessage::STATUSTEXT(first) = g.poll(t0).unwrap() else {
            panic!()
        };
        assert_eq!(first.text.to_str().unwrap(), "MASC: engine failure");
        assert_eq!(first.severity, MavSeverity::MAV_SEVERITY_CRITICAL);
        assert!(g.poll(t0 + Duration::from_millis(500)).is_none());
        assert!(g.poll(t0 + Duration::from_millis(1000)).is_some());
    }
}
