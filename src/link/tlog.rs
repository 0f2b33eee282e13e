//! Telemetry logs in the MAVProxy / pymavlink `.tlog` format: each frame is
//! preceded by an 8-byte big-endian timestamp in microseconds (wall clock at
//! recording). Reading only here; writing arrives with the flight-log issue.

use super::frame::{Frame, FrameDecoder, FrameStats};

/// One record of a tlog.
#[derive(Debug, Clone)]
pub struct TlogRecord {
    /// Wall-clock time of recording, µs since the Unix epoch.
    pub wall_us: u64,
    pub frame: Frame,
}

/// Parses a whole tlog held in memory. Records that do not decode are counted
/// in [`TlogReader::stats`] and skipped; the reader resynchronises on the next
/// record by searching for a plausible timestamp + start marker.
pub struct TlogReader<'a> {
    bytes: &'a [u8],
    pos: usize,
    decoder: FrameDecoder,
}

const TS_LEN: usize = 8;

impl<'a> TlogReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self {
            bytes,
            pos: 0,
            decoder: FrameDecoder::new(),
        }
    }

    pub fn stats(&self) -> FrameStats {
        self.decoder.stats()
    }

    /// Length of the frame starting at `at`, from its header.
    fn frame_len(&self, at: usize) -> Option<usize> {
        let b = self.bytes.get(at..)?;
        match *b.first()? {
            0xFD => {
                let len = usize::from(*b.get(1)?);
                let signed = b.get(2)? & 0x01 != 0;
                Some(10 + len + 2 + if signed { 13 } else { 0 })
            }
            0xFE => Some(6 + usize::from(*b.get(1)?) + 2),
            _ => None,
        }
    }
}

impl Iterator for TlogReader<'_> {
    type Item = TlogRecord;

    fn next(&mut self) -> Option<TlogRecord> {
        while self.pos + TS_LEN < self.bytes.len() {
            let ts_bytes: [u8; TS_LEN] = self.bytes[self.pos..self.pos + TS_LEN].try_into().ok()?;
            let wall_us = u64::from_be_bytes(ts_bytes);
            let at = self.pos + TS_LEN;
            let Some(len) = self.frame_len(at).filter(|l| at + l <= self.bytes.len()) else {
                // Not a record boundary: move on a byte and look again.
                self.pos += 1;
                continue;
            };
            self.decoder.push(&self.bytes[at..at + len]);
            let frame = self.decoder.next_frame();
            self.decoder.end_of_datagram();
            match frame {
                Some(frame) => {
                    self.pos = at + len;
                    return Some(TlogRecord { wall_us, frame });
                }
                None => self.pos += 1,
            }
        }
        None
    }
}
