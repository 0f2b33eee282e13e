//! MAVLink 2 message signing (mavlink.io/en/guide/message_signing.html): the
//! daemon signs what it sends and, when required, accepts only frames
//! signed with the shared key — so nobody else on the link can steer it.
//! The crate's implementation does the SHA-256 and the replay timestamps;
//! this module loads the key safely and says what it refused.

use std::path::{Path, PathBuf};

use mavlink::{MAVLinkV2MessageRaw, MavHeader, Message, SigningConfig, SigningData};

#[derive(Debug, thiserror::Error)]
pub enum SigningError {
    #[error("cannot read the signing key {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("the signing key {} is readable by group or others (mode {mode:o}): chmod 600 it", path.display())]
    Permissions { path: PathBuf, mode: u32 },
    #[error("the signing key {} must be 32 bytes, raw or as 64 hex digits", path.display())]
    Format { path: PathBuf },
}

/// The link's signing: the key (never printed) and whether unsigned frames
/// from the autopilot are refused.
pub struct Signing {
    data: SigningData,
    pub require_signed: bool,
}

impl std::fmt::Debug for Signing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never the key, not even in a debug print.
        f.debug_struct("Signing")
            .field("require_signed", &self.require_signed)
            .finish_non_exhaustive()
    }
}

impl Signing {
    pub fn from_key(key: [u8; 32], link_id: u8, require_signed: bool) -> Self {
        Self {
            data: SigningData::from_config(SigningConfig::new(key, link_id, true, !require_signed)),
            require_signed,
        }
    }

    /// Loads the key from `path`: 32 raw bytes, or 64 hex digits (a
    /// trailing newline allowed). The file must not be readable by group or
    /// others.
    ///
    /// # Errors
    /// Unreadable, too open, or not a 32-byte key.
    pub fn load(path: &Path, link_id: u8, require_signed: bool) -> Result<Self, SigningError> {
        let read = |source| SigningError::Read {
            path: path.to_path_buf(),
            source,
        };
        let meta = std::fs::metadata(path).map_err(read)?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(SigningError::Permissions {
                    path: path.to_path_buf(),
                    mode,
                });
            }
        }
        let bytes = std::fs::read(path).map_err(read)?;
        let key = parse_key(&bytes).ok_or_else(|| SigningError::Format {
            path: path.to_path_buf(),
        })?;
        Ok(Self::from_key(key, link_id, require_signed))
    }

    /// A signed MAVLink 2 frame.
    pub fn sign<M: Message>(&self, header: MavHeader, message: &M) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, message);
        self.data.sign_message(&mut raw);
        raw.raw_bytes().to_vec()
    }

    /// Whether a whole MAVLink 2 frame (CRC already checked) passes: signed
    /// with our key and newer than the last from its stream, or unsigned
    /// while unsigned frames are allowed.
    pub fn verify(&self, frame: &[u8]) -> bool {
        let mut buf = [0u8; mavlink::consts::MAX_FRAME_SIZE];
        if frame.len() > buf.len() {
            return false;
        }
        buf[..frame.len()].copy_from_slice(frame);
        self.data
            .verify_signature(&MAVLinkV2MessageRaw::from_bytes_unparsed(buf))
    }
}

fn parse_key(bytes: &[u8]) -> Option<[u8; 32]> {
    if bytes.len() == 32 {
        return bytes.try_into().ok();
    }
    let text = std::str::from_utf8(bytes).ok()?.trim();
    if text.len() != 64 {
        return None;
    }
    let mut key = [0u8; 32];
    for (i, k) in key.iter_mut().enumerate() {
        *k = u8::from_str_radix(text.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::frame::{encode_v2, MavMessage};
    use mavlink::dialects::ardupilotmega::HEARTBEAT_DATA;

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    fn header(seq: u8) -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        }
    }

    #[test]
    fn signed_frames_verify_and_tampered_or_foreign_ones_do_not() {
        let ours = Signing::from_key([7; 32], 0, true);
        let theirs = Signing::from_key([7; 32], 0, true);
        let f = ours.sign(header(0), &hb());
        assert_eq!(f[2] & 0x01, 0x01, "IFLAG_SIGNED");
        assert!(theirs.verify(&f));
        // Replayed: same timestamp from the same stream.
        assert!(!theirs.verify(&f), "a replayed frame is refused");
        let mut tampered = ours.sign(header(1), &hb());
        let n = tampered.len();
        tampered[n - 1] ^= 1;
        assert!(!theirs.verify(&tampered));
        let stranger = Signing::from_key([8; 32], 0, true);
        assert!(!theirs.verify(&stranger.sign(header(2), &hb())));
        // Unsigned: refused when required, accepted otherwise.
        let unsigned = encode_v2(header(3), &hb());
        assert!(!theirs.verify(&unsigned));
        assert!(Signing::from_key([7; 32], 0, false).verify(&unsigned));
    }

    #[test]
    fn the_key_file_must_be_private_and_well_formed() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("masc-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("key");
        std::fs::write(&path, format!("{}\n", "ab".repeat(32))).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = Signing::load(&path, 0, true).unwrap_err();
        assert!(matches!(e, SigningError::Permissions { .. }), "{e}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let s = Signing::load(&path, 0, true).unwrap();
        assert!(!format!("{s:?}").contains("ab"), "the key never prints");
        std::fs::write(&path, "too short").unwrap();
        assert!(matches!(
            Signing::load(&path, 0, true).unwrap_err(),
            SigningError::Format { .. }
        ));
    }
}
