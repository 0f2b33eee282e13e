//! Telemetry logs in the MAVProxy / pymavlink `.tlog` format: each frame is
//! preceded by an 8-byte big-endian timestamp in microseconds (wall clock at
//! recording). [`TlogReader`] reads them, [`TlogWriter`] writes the daemon's
//! flight log, rotated by size.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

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

/// The wall clock now as a `.tlog` record's timestamp, µs since the epoch.
pub fn wall_us_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Writes every frame in and out as a `.tlog`, starting a new file when the
/// current one passes `max_bytes`. Files are `masc-<unix seconds>-<n>.tlog`
/// in the directory; nothing is ever overwritten.
#[derive(Debug)]
pub struct TlogWriter {
    dir: PathBuf,
    stem: String,
    max_bytes: u64,
    index: u32,
    written: u64,
    file: BufWriter<File>,
    path: PathBuf,
}

impl TlogWriter {
    /// Creates the directory if needed and opens the first file.
    ///
    /// # Errors
    /// The directory or the file cannot be created.
    pub fn create(dir: &Path, max_bytes: u64) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let unix_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let stem = format!("masc-{unix_s}");
        let (file, path) = Self::open(dir, &stem, 0)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            stem,
            max_bytes: max_bytes.max(1024),
            index: 0,
            written: 0,
            file,
            path,
        })
    }

    fn open(dir: &Path, stem: &str, index: u32) -> std::io::Result<(BufWriter<File>, PathBuf)> {
        let path = dir.join(format!("{stem}-{index}.tlog"));
        let file = File::options().create_new(true).write(true).open(&path)?;
        Ok((BufWriter::new(file), path))
    }

    /// The file being written now.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one frame with an explicit timestamp (µs since the epoch).
    ///
    /// # Errors
    /// Writing or rotating failed.
    pub fn write_at(&mut self, wall_us: u64, frame_bytes: &[u8]) -> std::io::Result<()> {
        if self.written >= self.max_bytes {
            self.file.flush()?;
            self.index += 1;
            let (file, path) = Self::open(&self.dir, &self.stem, self.index)?;
            self.file = file;
            self.path = path;
            self.written = 0;
        }
        self.file.write_all(&wall_us.to_be_bytes())?;
        self.file.write_all(frame_bytes)?;
        self.written += (TS_LEN + frame_bytes.len()) as u64;
        Ok(())
    }

    /// Pushes buffered records to the file.
    ///
    /// # Errors
    /// The write failed.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::frame::encode_v2;
    use mavlink::dialects::ardupilotmega::ATTITUDE_DATA;
    use mavlink::MavHeader;

    #[test]
    fn written_logs_read_back_and_rotate_by_size() {
        let dir = std::env::temp_dir().join(format!("masc-tlog-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = TlogWriter::create(&dir, 2048).unwrap();
        let hdr = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        for i in 0..200u32 {
            let m = crate::link::MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: i,
                ..Default::default()
            });
            w.write_at(1_000_000 + u64::from(i), &encode_v2(hdr, &m))
                .unwrap();
        }
        w.flush().unwrap();
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort_by_key(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .rsplit('-')
                .next()
                .unwrap()
                .trim_end_matches(".tlog")
                .parse::<u32>()
                .unwrap()
        });
        assert!(files.len() >= 3, "rotated: {files:?}");
        let mut n = 0u32;
        for f in &files {
            let bytes = std::fs::read(f).unwrap();
            assert!(
                bytes.len() as u64 <= 2048 + 64,
                "each file stays near the limit"
            );
            for rec in TlogReader::new(&bytes) {
                assert_eq!(rec.wall_us, 1_000_000 + u64::from(n));
                n += 1;
            }
        }
        assert_eq!(n, 200, "every frame in order");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
