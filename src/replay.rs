//! `masc replay`: the daemon's monitoring and planning path over a recorded
//! flight, at the vehicle's own clock. Sends nothing.

use std::time::Duration;

use tokio::time::Instant;

use crate::daemon::{Event, Session};
use crate::link::tlog::TlogReader;

/// What a replay went through.
#[derive(Debug, Clone, Default)]
pub struct ReplayResult {
    pub records: usize,
    pub events: Vec<Event>,
}

/// Feeds every frame of the tlog `bytes` to `session`, with the link clock
/// following the recording's own timestamps (so heartbeat timing is as it
/// was), and collects the events.
pub fn replay(session: &mut Session, bytes: &[u8]) -> ReplayResult {
    let base = Instant::now();
    let mut first_wall_us = None;
    let mut out = ReplayResult::default();
    for rec in TlogReader::new(bytes) {
        let first = *first_wall_us.get_or_insert(rec.wall_us);
        let now = base + Duration::from_micros(rec.wall_us.saturating_sub(first));
        // Replies (interval requests) go nowhere: this is a recording.
        let _ = session.on_frame(rec.frame, now);
        let _ = session.on_tick(now);
        out.events.extend(session.drain_events());
        out.records += 1;
    }
    out
}
