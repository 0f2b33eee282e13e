//! `masc replay`: the daemon's monitoring and planning path over a recorded
//! flight, at the vehicle's own clock. Sends nothing.

use std::time::Duration;

use tokio::time::Instant;

use crate::daemon::{Event, Session};
use crate::link::tlog::TlogReader;
use crate::params::DaemonParams;

/// The parameters a replay runs with. A recording cannot answer: the
/// executive plans and says what it would fly but asks for no mode and
/// streams nothing, and no rally list is asked for (only the sites given
/// count; a download would only time out into a warning).
pub fn recording_params(mut p: DaemonParams) -> DaemonParams {
    p.executive.take_control = false;
    p.sites.use_rally_points = false;
    p
}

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
