//! MAVLink framing: bytes → validated frames, messages → bytes.
//!
//! The decoder is ours rather than the `mavlink` crate's reader because a
//! companion must *count* what it throws away (garbage, truncated frames, bad
//! checksums, unknown messages) and must never block or fail on it. Message
//! payloads are still decoded by the crate's generated dialect code.

use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use serde::Serialize;

use super::ids::{ComponentAddr, ComponentId, SystemId};

/// The dialect the daemon speaks (ardupilotmega includes common).
pub type MavMessage = mavlink::dialects::ardupilotmega::MavMessage;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const V1_HEADER_LEN: usize = 6; // stx, len, seq, sys, comp, msgid
const V2_HEADER_LEN: usize = 10; // stx, len, incompat, compat, seq, sys, comp, msgid[3]
const CRC_LEN: usize = 2;
const SIGNATURE_LEN: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;
/// The decoder never holds more than this many unparsed bytes: a flood of
/// garbage costs counted bytes, not memory.
const MAX_BUFFER_LEN: usize = 16 * 1024;

/// One validated frame from the wire.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub sequence: u8,
    pub source: ComponentAddr,
    /// MAVLink 2 signature present (verified only where signing is configured).
    pub signed: bool,
    pub message: MavMessage,
    /// The frame's bytes as received (for the flight log).
    pub raw: Vec<u8>,
    /// The network address it came from (UDP links; `None` on a byte
    /// stream, where only one peer can be at the other end).
    pub from: Option<std::net::SocketAddr>,
}

/// What the decoder saw, by kind. Monotonic counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FrameStats {
    /// Frames with a good checksum whose payload decoded.
    pub frames_ok: u64,
    /// Bytes that could not belong to any frame (noise before a start marker).
    pub bytes_skipped: u64,
    /// Candidate frames whose checksum failed.
    pub bad_crc: u64,
    /// Candidate frames with a message id the dialect does not know (their
    /// checksum cannot be verified; noise often looks like this too).
    pub unknown_message: u64,
    /// Frames with a good checksum whose payload did not decode (bad enum value).
    pub undecodable: u64,
    /// Frames cut short (end of a datagram, or of the buffer).
    pub truncated: u64,
    /// MAVLink 2 frames with incompatibility flags we do not understand.
    pub bad_flags: u64,
    /// Signed frames whose signature or timestamp did not verify (wrong
    /// key, tampered, replayed), with signing configured.
    pub bad_signature: u64,
    /// Unsigned frames refused because signing is required.
    pub unsigned_refused: u64,
}

impl FrameStats {
    /// Everything that was thrown away, in frames (skipped bytes not counted).
    pub fn rejected_frames(&self) -> u64 {
        self.bad_crc
            + self.unknown_message
            + self.undecodable
            + self.truncated
            + self.bad_flags
            + self.bad_signature
            + self.unsigned_refused
    }
}

/// Turns a byte stream into frames. Feed it with [`FrameDecoder::push`], drain
/// it with [`FrameDecoder::next_frame`]. Pure: no I/O, no clock.
#[derive(Debug, Default)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    stats: FrameStats,
    /// With signing configured, frames are checked before they are decoded.
    signing: Option<std::sync::Arc<super::signing::Signing>>,
}

// A short-lived return value that lives on the stack; boxing the frame
// would cost an allocation per frame for nothing.
#[allow(clippy::large_enum_variant)]
enum Scan {
    /// Need more bytes.
    Incomplete,
    /// A frame (good or bad) of this many bytes is at the front.
    Consumed(usize, Option<Frame>),
    /// The start marker at the front is not a frame: drop one byte, rescan.
    Resync,
}

impl FrameDecoder {
    pub fn new() -> Self {
        Self::default()
    }

    /// A decoder that verifies signatures (and refuses unsigned frames when
    /// `signing.require_signed`).
    pub fn with_signing(signing: std::sync::Arc<super::signing::Signing>) -> Self {
        Self {
            signing: Some(signing),
            ..Self::default()
        }
    }

    pub fn stats(&self) -> FrameStats {
        self.stats
    }

    /// Appends received bytes. If the buffer would exceed its bound, the oldest
    /// bytes are dropped (and counted as skipped): a stream of noise can never
    /// grow memory.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
        if self.buf.len() > MAX_BUFFER_LEN {
            let excess = self.buf.len() - MAX_BUFFER_LEN;
            self.buf.drain(..excess);
            self.stats.bytes_skipped += excess as u64;
        }
    }

    /// Datagram transports carry whole frames: whatever is left at the end of
    /// a datagram is a truncated frame, not the start of the next one.
    pub fn end_of_datagram(&mut self) {
        if !self.buf.is_empty() {
            if self.buf.iter().any(|&b| b == STX_V1 || b == STX_V2) {
                self.stats.truncated += 1;
            } else {
                self.stats.bytes_skipped += self.buf.len() as u64;
            }
            self.buf.clear();
        }
    }

    /// The next valid frame in the buffer, if a complete one is there.
    pub fn next_frame(&mut self) -> Option<Frame> {
        loop {
            let start = match self.buf.iter().position(|&b| b == STX_V1 || b == STX_V2) {
                Some(i) => i,
                None => {
                    self.stats.bytes_skipped += self.buf.len() as u64;
                    self.buf.clear();
                    return None;
                }
            };
            if start > 0 {
                self.stats.bytes_skipped += start as u64;
                self.buf.drain(..start);
            }
            match self.scan_front() {
                Scan::Incomplete => return None,
                Scan::Resync => {
                    self.buf.drain(..1);
                }
                Scan::Consumed(len, frame) => {
                    self.buf.drain(..len);
                    if let Some(f) = frame {
                        self.stats.frames_ok += 1;
                        return Some(f);
                    }
                }
            }
        }
    }

    fn scan_front(&mut self) -> Scan {
        let b = &self.buf;
        let (version, header_len) = if b[0] == STX_V2 {
            (MavlinkVersion::V2, V2_HEADER_LEN)
        } else {
            (MavlinkVersion::V1, V1_HEADER_LEN)
        };
        if b.len() < header_len {
            return Scan::Incomplete;
        }
        let payload_len = usize::from(b[1]);
        let (sequence, system, component, msg_id, signed) = match version {
            MavlinkVersion::V2 => {
                let incompat = b[2];
                if incompat & !IFLAG_SIGNED != 0 {
                    self.stats.bad_flags += 1;
                    return Scan::Resync;
                }
                let id = u32::from_le_bytes([b[7], b[8], b[9], 0]);
                (b[4], b[5], b[6], id, incompat & IFLAG_SIGNED != 0)
            }
            MavlinkVersion::V1 => (b[2], b[3], b[4], u32::from(b[5]), false),
        };
        let frame_len = header_len + payload_len + CRC_LEN + if signed { SIGNATURE_LEN } else { 0 };
        if b.len() < frame_len {
            return Scan::Incomplete;
        }
        let crc_at = header_len + payload_len;
        let crc_wire = u16::from_le_bytes([b[crc_at], b[crc_at + 1]]);
        let payload = &b[header_len..crc_at];
        let crc_calc = mavlink::calculate_crc(&b[1..crc_at], MavMessage::extra_crc(msg_id));
        if crc_calc != crc_wire {
            // Never skip a whole frame on a length we could not verify: the
            // "frame" may be noise holding a start marker, and skipping its
            // claimed length would swallow the good frames behind it. Drop
            // only the marker and rescan.
            match MavMessage::parse(version, msg_id, payload) {
                Err(mavlink::error::ParserError::UnknownMessage { .. }) => {
                    self.stats.unknown_message += 1
                }
                _ => self.stats.bad_crc += 1,
            }
            return Scan::Resync;
        }
        // The checksum holds, so the length is right: a frame that fails the
        // signature check is skipped whole.
        if let Some(sig) = &self.signing {
            let passes = match version {
                MavlinkVersion::V2 => sig.verify(&b[..frame_len]),
                MavlinkVersion::V1 => !sig.require_signed,
            };
            if !passes {
                if signed {
                    self.stats.bad_signature += 1;
                } else {
                    self.stats.unsigned_refused += 1;
                }
                return Scan::Consumed(frame_len, None);
            }
        }
        match MavMessage::parse(version, msg_id, payload) {
            Ok(message) => Scan::Consumed(
                frame_len,
                Some(Frame {
                    raw: b[..frame_len].to_vec(),
                    version,
                    sequence,
                    source: ComponentAddr {
                        system: SystemId(system),
                        component: ComponentId(component),
                    },
                    signed,
                    message,
                    from: None,
                }),
            ),
            Err(mavlink::error::ParserError::UnknownMessage { .. }) => {
                self.stats.unknown_message += 1;
                Scan::Consumed(frame_len, None)
            }
            Err(_) => {
                self.stats.undecodable += 1;
                Scan::Consumed(frame_len, None)
            }
        }
    }
}

/// Serialises our outgoing messages as MAVLink 2 with a running sequence.
#[derive(Debug)]
pub struct FrameEncoder {
    source: ComponentAddr,
    sequence: u8,
    signing: Option<std::sync::Arc<super::signing::Signing>>,
}

impl FrameEncoder {
    pub fn new(source: ComponentAddr) -> Self {
        Self {
            source,
            sequence: 0,
            signing: None,
        }
    }

    /// Who the frames are from.
    pub fn addr(&self) -> ComponentAddr {
        self.source
    }

    /// Signs every frame from now on.
    pub fn sign_with(&mut self, signing: std::sync::Arc<super::signing::Signing>) {
        self.signing = Some(signing);
    }

    pub fn source(&self) -> ComponentAddr {
        self.source
    }

    /// One MAVLink 2 frame carrying `message`.
    pub fn encode(&mut self, message: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: u32::from(self.source.system.0),
            component_id: self.source.component.0,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        match &self.signing {
            Some(s) => s.sign(header, message),
            None => encode_v2(header, message),
        }
    }
}

/// One MAVLink 2 frame with an explicit header (tests, the bridge).
pub fn encode_v2(header: MavHeader, message: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(header, message);
    raw.raw_bytes().to_vec()
}

/// One MAVLink 1 frame (tests: the daemon accepts MAVLink 1 but never sends it).
pub fn encode_v1(header: MavHeader, message: &MavMessage) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV1MessageRaw::new();
    raw.serialize_message(header, message);
    raw.raw_bytes().to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, HEARTBEAT_DATA};

    fn hdr(system: u8, seq: u8) -> MavHeader {
        MavHeader {
            system_id: u32::from(system),
            component_id: 1,
            sequence: seq,
        }
    }

    fn attitude(roll: f32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 1234,
            roll,
            pitch: -0.1,
            yaw: 1.5,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.0,
        })
    }

    #[test]
    fn decodes_v1_and_v2_back_to_back() {
        let mut d = FrameDecoder::new();
        let mut bytes = encode_v2(hdr(1, 7), &attitude(0.25));
        bytes.extend(encode_v1(
            hdr(1, 8),
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        ));
        d.push(&bytes);
        let f1 = d.next_frame().expect("v2 frame");
        assert_eq!(f1.version, MavlinkVersion::V2);
        assert_eq!(f1.sequence, 7);
        assert_eq!(f1.message, attitude(0.25));
        let f2 = d.next_frame().expect("v1 frame");
        assert_eq!(f2.version, MavlinkVersion::V1);
        assert!(matches!(f2.message, MavMessage::HEARTBEAT(_)));
        assert!(d.next_frame().is_none());
        assert_eq!(d.stats().frames_ok, 2);
        assert_eq!(d.stats().rejected_frames(), 0);
    }

    #[test]
    fn a_frame_split_across_pushes_waits_for_the_rest() {
        let bytes = encode_v2(hdr(1, 0), &attitude(0.5));
        let mut d = FrameDecoder::new();
        for chunk in bytes.chunks(3) {
            assert!(d.next_frame().is_none());
            d.push(chunk);
        }
        assert_eq!(d.next_frame().map(|f| f.message), Some(attitude(0.5)));
    }

    #[test]
    fn bad_crc_is_counted_and_the_next_frame_survives() {
        let mut bad = encode_v2(hdr(1, 0), &attitude(0.1));
        let n = bad.len();
        bad[n - 1] ^= 0xFF;
        let mut d = FrameDecoder::new();
        d.push(&bad);
        d.push(&encode_v2(hdr(1, 1), &attitude(0.2)));
        assert_eq!(d.next_frame().map(|f| f.message), Some(attitude(0.2)));
        assert!(d.stats().bad_crc >= 1);
    }

    #[test]
    fn unknown_message_ids_are_skipped_whole() {
        // Given a well-formed v2 frame with an id no dialect defines.
        let mut frame = vec![STX_V2, 2, 0, 0, 0, 1, 1, 0x10, 0x27, 0x0F, 0xAA, 0xBB];
        let crc = mavlink::calculate_crc(&frame[1..], 0);
        frame.extend(crc.to_le_bytes());
        let mut d = FrameDecoder::new();
        d.push(&frame);
        d.push(&encode_v2(hdr(1, 1), &attitude(0.3)));
        assert_eq!(d.next_frame().map(|f| f.message), Some(attitude(0.3)));
        assert_eq!(d.stats().unknown_message, 1);
        assert_eq!(d.stats().bad_crc, 0);
    }

    #[test]
    fn truncated_datagram_is_counted_not_carried_over() {
        let full = encode_v2(hdr(1, 0), &attitude(0.4));
        let mut d = FrameDecoder::new();
        d.push(&full[..full.len() - 4]);
        assert!(d.next_frame().is_none());
        d.end_of_datagram();
        d.push(&full);
        assert_eq!(d.next_frame().map(|f| f.message), Some(attitude(0.4)));
        assert_eq!(d.stats().truncated, 1);
    }

    #[test]
    fn garbage_is_bounded_and_counted() {
        let mut d = FrameDecoder::new();
        let noise: Vec<u8> = (0..100_000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8 & 0x7F)
            .collect();
        d.push(&noise);
        assert!(d.buf.len() <= MAX_BUFFER_LEN);
        assert!(d.next_frame().is_none());
        assert_eq!(d.stats().bytes_skipped, 100_000);
    }

    #[test]
    fn encoder_numbers_frames_and_decodes_back() {
        let me = ComponentAddr {
            system: SystemId(1),
            component: ComponentId(191),
        };
        let mut enc = FrameEncoder::new(me);
        let mut d = FrameDecoder::new();
        for _ in 0..3 {
            d.push(&enc.encode(&attitude(0.0)));
        }
        let seqs: Vec<u8> = std::iter::from_fn(|| d.next_frame())
            .map(|f| f.sequence)
            .collect();
        assert_eq!(seqs, vec![0, 1, 2]);
    }
}
