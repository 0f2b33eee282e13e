//! The daemon's disk: the events file, the flight log (`.tlog`) and the
//! state snapshot, written on a thread of their own so that the control
//! loop never waits on the disk.
//!
//! Why: a write can block for seconds when the disk is busy (an SD card on
//! a companion computer is known for it; here, the tests' `/tmp` under a
//! full suite). Measured over UDP: two daemons, each writing its files from
//! the control loop, stopped reading telemetry at the same instant for
//! 2.6 s of wall time while their bridges flew on (22 s of vehicle time at
//! 8×), and in another run one stopped for 0.94 s on the short final: no
//! attitude target for 3 s, ArduPlane's GUIDED fell back to its own loiter
//! at 70 m, and the aircraft touched down 98 m beside the runway. The
//! loop now only queues what is to be written.
//!
//! The queue is bounded ([`CAPACITY`] records): a disk that never comes
//! back must not take the memory with it. A record that does not fit is
//! dropped and counted ([`Recorder::dropped`]), never waited for; frames
//! (the bulk) are dropped first, when the queue is three quarters full, so
//! that the events and the snapshot (a few a second) keep the last quarter.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use crate::daemon::Event;
use crate::link::tlog::{self, TlogWriter};

/// Records the queue holds before it drops: at the ~700 frames a second
/// in and out of a flight over UDP at 8× (about 90 a second in real
/// time), 23 s of a stalled disk (3 minutes in real time), a few MB.
pub const CAPACITY: usize = 16_384;

/// Records written between two flushes at most.
const BATCH: usize = 1024;

/// What the loop asks to be written.
enum Record {
    /// A frame in or out, stamped when the loop saw it (µs since the epoch).
    Frame {
        wall_us: u64,
        bytes: Vec<u8>,
    },
    Event(Event),
    /// The whole state; only the newest of a batch is written.
    Snapshot(serde_json::Value),
}

/// Where the records go; each is optional.
#[derive(Default)]
pub struct Sinks {
    /// The events file, one JSON object a line.
    pub events: Option<Box<dyn Write + Send>>,
    /// The flight log.
    pub tlog: Option<TlogWriter>,
    /// The snapshot file, rewritten whole (a temporary file, then renamed).
    pub snapshot: Option<PathBuf>,
}

/// The loop's end of the disk writer.
pub struct Recorder {
    tx: Option<SyncSender<Record>>,
    /// Set by the writer when it has written everything it was sent.
    done_rx: Option<Receiver<()>>,
    dropped: AtomicU64,
    /// Records queued and not yet taken by the writer.
    queued: Arc<AtomicUsize>,
    /// Frames are dropped from this many queued records on.
    frame_limit: usize,
    frames: bool,
    events: bool,
    snapshots: bool,
}

impl Recorder {
    /// Starts the writer thread for `sinks` (none if there is nothing to
    /// write) with a queue of `capacity` records.
    pub fn start(sinks: Sinks, capacity: usize) -> Self {
        let (frames, events, snapshots) = (
            sinks.tlog.is_some(),
            sinks.events.is_some(),
            sinks.snapshot.is_some(),
        );
        let mut recorder = Self {
            tx: None,
            done_rx: None,
            dropped: AtomicU64::new(0),
            queued: Arc::new(AtomicUsize::new(0)),
            frame_limit: capacity.max(1) * 3 / 4,
            frames,
            events,
            snapshots,
        };
        if !(frames || events || snapshots) {
            return recorder;
        }
        let (tx, rx) = mpsc::sync_channel(capacity.max(1));
        let (done_tx, done_rx) = mpsc::channel();
        let queued = Arc::clone(&recorder.queued);
        let spawned = std::thread::Builder::new()
            .name("masc-recorder".into())
            .spawn(move || {
                write_all(&rx, sinks, &queued);
                let _ = done_tx.send(());
            });
        match spawned {
            Ok(_) => {
                recorder.tx = Some(tx);
                recorder.done_rx = Some(done_rx);
            }
            // Without the thread nothing is written; the loop flies on.
            Err(e) => {
                tracing::error!(error = %e, "cannot start the disk writer; nothing will be recorded");
            }
        }
        recorder
    }

    /// Records a frame in or out, stamped now.
    pub fn frame(&self, bytes: &[u8]) {
        if self.frames {
            if self.queued.load(Ordering::Relaxed) >= self.frame_limit {
                self.count_drop();
                return;
            }
            self.queue(Record::Frame {
                wall_us: tlog::wall_us_now(),
                bytes: bytes.to_vec(),
            });
        }
    }

    /// Records an event.
    pub fn event(&self, event: &Event) {
        if self.events {
            self.queue(Record::Event(event.clone()));
        }
    }

    /// Whether a snapshot is wanted (it is built only then).
    pub fn wants_snapshot(&self) -> bool {
        self.snapshots
    }

    /// Records the state snapshot.
    pub fn snapshot(&self, body: serde_json::Value) {
        if self.snapshots {
            self.queue(Record::Snapshot(body));
        }
    }

    /// Records dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    fn queue(&self, record: Record) {
        let Some(tx) = &self.tx else { return };
        // Counted before the send: the writer may take it at once.
        self.queued.fetch_add(1, Ordering::Relaxed);
        match tx.try_send(record) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                self.queued.fetch_sub(1, Ordering::Relaxed);
                self.count_drop();
            }
            // The writer is gone (it panicked): nothing more can be written.
            Err(TrySendError::Disconnected(_)) => {
                self.queued.fetch_sub(1, Ordering::Relaxed);
                if self.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::error!("the disk writer has stopped: nothing more is recorded");
                }
            }
        }
    }

    fn count_drop(&self) {
        if self.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
            tracing::warn!("the disk is not keeping up: records are being dropped (counted)");
        }
    }

    /// Ends the recording: waits up to `timeout` for the writer to put
    /// everything queued on the disk. Returns whether it did.
    pub fn finish(mut self, timeout: Duration) -> bool {
        drop(self.tx.take());
        let written = match self.done_rx.take() {
            None => true,
            Some(rx) => match rx.recv_timeout(timeout) {
                Ok(()) => true,
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => false,
            },
        };
        if !written {
            tracing::error!(
                timeout_s = timeout.as_secs_f64(),
                "the disk did not take the last records in time"
            );
        }
        let dropped = self.dropped();
        if dropped > 0 {
            tracing::warn!(dropped, "records dropped while the disk was not keeping up");
        }
        written
    }
}

/// The writer thread: everything from `rx`, in order, until the loop's end
/// is dropped; the files are flushed after each batch, so what the loop
/// queued is on its way to the disk within one batch.
fn write_all(rx: &Receiver<Record>, mut sinks: Sinks, queued: &AtomicUsize) {
    let mut events = sinks.events.take().map(BufWriter::new);
    // The events file's error is said once; the file is kept (the next
    // write may succeed: a full disk can be cleared).
    let mut events_error_said = false;
    let mut events_failed = |err: &std::io::Error| {
        if !std::mem::replace(&mut events_error_said, true) {
            tracing::error!(error = %err, "cannot write the events file");
        }
    };
    while let Ok(first) = rx.recv() {
        let mut snapshot = None;
        // A batch is bounded so that the files are flushed (and the newest
        // snapshot written) even while records keep coming.
        for record in std::iter::once(first).chain(rx.try_iter().take(BATCH)) {
            queued.fetch_sub(1, Ordering::Relaxed);
            match record {
                Record::Frame { wall_us, bytes } => {
                    on_tlog(&mut sinks.tlog, |t| t.write_at(wall_us, &bytes));
                }
                Record::Event(e) => {
                    if let Some(f) = events.as_mut() {
                        let written = serde_json::to_writer(&mut *f, &e)
                            .map_err(std::io::Error::from)
                            .and_then(|()| f.write_all(b"\n"));
                        if let Err(err) = written {
                            events_failed(&err);
                        }
                    }
                }
                Record::Snapshot(body) => snapshot = Some(body),
            }
        }
        // The writes above mostly only filled buffers: the disk's answer
        // (a full disk, an I/O error) comes here.
        if let Some(Err(err)) = events.as_mut().map(Write::flush) {
            events_failed(&err);
        }
        on_tlog(&mut sinks.tlog, TlogWriter::flush);
        if let (Some(path), Some(body)) = (&sinks.snapshot, snapshot) {
            write_snapshot(path, &body);
        }
    }
}

/// `op` on the flight log, if it is still kept; one that fails is
/// reported and dropped: it must never stop the daemon.
fn on_tlog(tlog: &mut Option<TlogWriter>, op: impl FnOnce(&mut TlogWriter) -> std::io::Result<()>) {
    let Some(t) = tlog.as_mut() else { return };
    if let Err(e) = op(t) {
        tracing::error!(path = %t.path().display(), error = %e, "flight log failed; logging stops");
        *tlog = None;
    }
}

/// Writes the snapshot atomically (temp file + rename) so a reader never sees
/// half of it. Failures are logged, never fatal.
fn write_snapshot(path: &std::path::Path, body: &serde_json::Value) {
    let tmp = path.with_extension("tmp");
    let result = File::create(&tmp)
        .and_then(|mut f| f.write_all(&serde_json::to_vec_pretty(body).unwrap_or_default()))
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        tracing::warn!(path = %path.display(), error = %e, "cannot write the snapshot");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Condvar, Mutex};

    fn event(n: u32) -> Event {
        Event {
            t_s: Some(f64::from(n)),
            event: "test",
            detail: serde_json::Map::new(),
        }
    }

    /// An events file on a disk that does not answer until released; it
    /// says when it is first asked.
    struct StalledDisk {
        released: Arc<(Mutex<bool>, Condvar)>,
        written: Arc<Mutex<Vec<u8>>>,
        asked: Option<mpsc::Sender<()>>,
    }

    impl Write for StalledDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if let Some(tx) = self.asked.take() {
                let _ = tx.send(());
            }
            let (lock, cv) = &*self.released;
            let mut released = lock.lock().unwrap();
            while !*released {
                released = cv.wait(released).unwrap();
            }
            self.written.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_stalled_disk_never_holds_up_the_loop_and_what_it_drops_is_counted() {
        // Given an events file whose disk does not answer,
        let released = Arc::new((Mutex::new(false), Condvar::new()));
        let written = Arc::new(Mutex::new(Vec::new()));
        let disk = StalledDisk {
            released: Arc::clone(&released),
            written: Arc::clone(&written),
            asked: None,
        };
        let r = Recorder::start(
            Sinks {
                events: Some(Box::new(disk)),
                ..Sinks::default()
            },
            100,
        );
        // when the loop records far more than the queue holds (were any of
        // these calls to wait for the disk, this test would never end: the
        // disk is released only after them),
        for n in 0..1000 {
            r.event(&event(n));
        }
        // then none of them waited, and what did not fit was dropped and
        // counted (kept: the queue's 100 and what the writer's 8 KiB buffer
        // took before the disk stopped it, about 270);
        let dropped = r.dropped();
        assert!((500..1000).contains(&dropped), "dropped {dropped}");
        // and once the disk answers, everything kept is written, in order.
        *released.0.lock().unwrap() = true;
        released.1.notify_all();
        assert!(r.finish(Duration::from_secs(30)));
        let text = String::from_utf8(written.lock().unwrap().clone()).unwrap();
        let ts: Vec<f64> = text
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["t_s"]
                    .as_f64()
                    .unwrap()
            })
            .collect();
        assert_eq!(ts.len() as u64, 1000 - dropped);
        assert!(ts.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(ts[0], 0.0);
    }

    #[test]
    fn frames_are_dropped_first_so_that_the_events_keep_the_last_quarter() {
        // Given a flight log and an events file whose disk has stopped
        // answering with the writer stuck in it,
        let dir = std::env::temp_dir().join(format!("masc-recorder-q-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let released = Arc::new((Mutex::new(false), Condvar::new()));
        let written = Arc::new(Mutex::new(Vec::new()));
        let (asked_tx, asked_rx) = mpsc::channel();
        let disk = StalledDisk {
            released: Arc::clone(&released),
            written: Arc::clone(&written),
            asked: Some(asked_tx),
        };
        let r = Recorder::start(
            Sinks {
                events: Some(Box::new(disk)),
                tlog: Some(TlogWriter::create(&dir, 1 << 20).unwrap()),
                snapshot: None,
            },
            100,
        );
        r.event(&event(0));
        asked_rx.recv().unwrap();
        // when a flood of frames comes, and then events,
        for n in 0..1000u32 {
            r.frame(&n.to_be_bytes());
        }
        let frames_dropped = r.dropped();
        for n in 1..=30 {
            r.event(&event(n));
        }
        // then the frames stopped at three quarters of the queue, the events
        // took the rest, and only what did not fit at all was dropped;
        assert_eq!(frames_dropped, 1000 - 75);
        assert_eq!(r.dropped(), frames_dropped + 5);
        *released.0.lock().unwrap() = true;
        released.1.notify_all();
        assert!(r.finish(Duration::from_secs(30)));
        // and what was kept is on the disk: the first event and 25 more,
        // 75 frames of an 8-byte timestamp and 4 bytes.
        let text = String::from_utf8(written.lock().unwrap().clone()).unwrap();
        assert_eq!(text.lines().count(), 26);
        let tlog: usize = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| std::fs::read(e.unwrap().path()).unwrap().len())
            .sum();
        assert_eq!(tlog, 75 * 12);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn events_frames_and_the_newest_snapshot_reach_their_files() {
        let dir = std::env::temp_dir().join(format!("masc-recorder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let events_path = dir.join("events.jsonl");
        let snapshot_path = dir.join("snapshot.json");
        let r = Recorder::start(
            Sinks {
                events: Some(Box::new(File::create(&events_path).unwrap())),
                tlog: Some(TlogWriter::create(&dir.join("tlog"), 1 << 20).unwrap()),
                snapshot: Some(snapshot_path.clone()),
            },
            CAPACITY,
        );
        for n in 0..3 {
            r.event(&event(n));
            r.frame(&[0xFD, n as u8]);
            r.snapshot(serde_json::json!({ "n": n }));
        }
        let dropped = r.dropped();
        assert!(r.finish(Duration::from_secs(30)));
        assert_eq!(dropped, 0);
        let lines = std::fs::read_to_string(&events_path).unwrap();
        assert_eq!(lines.lines().count(), 3);
        let snap: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&snapshot_path).unwrap()).unwrap();
        assert_eq!(snap["n"], 2);
        let tlog = std::fs::read_dir(dir.join("tlog"))
            .unwrap()
            .map(|e| std::fs::read(e.unwrap().path()).unwrap())
            .next()
            .unwrap();
        // Three records of an 8-byte timestamp and a 2-byte frame.
        assert_eq!(tlog.len(), 3 * 10);
        assert_eq!(&tlog[8..10], &[0xFD, 0]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn with_nothing_to_write_no_thread_runs_and_nothing_is_dropped() {
        let r = Recorder::start(Sinks::default(), 1);
        for n in 0..10 {
            r.event(&event(n));
            r.frame(&[1, 2, 3]);
        }
        assert!(!r.wants_snapshot());
        assert_eq!(r.dropped(), 0);
        assert!(r.finish(Duration::from_millis(1)));
    }
}
