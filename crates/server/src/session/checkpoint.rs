//! The one encoding of a whole session: the checkpoints a state store keeps
//! and the `state` bytes of a `SessionSnapshot` message are the same bytes.
//!
//! ```text
//! "SKYHOLD\0"             8 bytes, says what the bytes are
//! format version          u32 little-endian (FORMAT_VERSION)
//! SHA-256 of the payload  32 bytes
//! payload                 CBOR of `SessionSnapshot`
//! ```
//!
//! CBOR is self-describing, so a field added to a configuration with a
//! serde default still reads older checkpoints; the checksum tells a damaged
//! checkpoint from one that merely fails to parse. A new layout that older
//! builds cannot read takes a new format version.

use ring::digest::{SHA256, digest};

use super::controller_session::SessionSnapshot;

/// The layout this build writes, and the only one it reads.
pub const FORMAT_VERSION: u32 = SessionSnapshot::VERSION;

const MAGIC: &[u8; 8] = b"SKYHOLD\0";
const HEADER: usize = MAGIC.len() + 4 + 32;

/// Why bytes are not a session this build can read; each names the part of
/// the encoding that is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unreadable {
    #[error("{0} bytes are too few for a skyhold session (at least {HEADER})")]
    TooShort(usize),
    #[error("not a skyhold session (it does not start with SKYHOLD)")]
    Foreign,
    #[error("format version {0} is not readable by this build (it reads {FORMAT_VERSION})")]
    Version(u32),
    #[error("the checksum does not match: the bytes are damaged")]
    Checksum,
    #[error("the checksum matches but the session does not decode: {0}")]
    Payload(String),
}

impl Unreadable {
    /// Whether the format version, rather than the content, is what is wrong.
    pub fn is_version(&self) -> bool {
        matches!(self, Unreadable::Version(_))
    }
}

/// Bytes before the CBOR payload.
pub const fn encode_header_len() -> usize {
    HEADER
}

/// The bytes of `snapshot`.
pub fn encode(snapshot: &SessionSnapshot) -> Vec<u8> {
    let mut payload = Vec::with_capacity(8 * 1024);
    ciborium::into_writer(snapshot, &mut payload).expect("a session always encodes");
    seal(&payload)
}

/// `payload` behind a header of this format version and its checksum.
pub fn seal(payload: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(digest(&SHA256, payload).as_ref());
    bytes.extend_from_slice(payload);
    bytes
}

/// The format version the bytes say they are in, if they are a session at all.
pub fn version_of(bytes: &[u8]) -> Option<u32> {
    let version = bytes.get(MAGIC.len()..MAGIC.len() + 4)?;
    bytes
        .starts_with(MAGIC)
        .then(|| u32::from_le_bytes(version.try_into().expect("4 bytes")))
}

/// The session the bytes hold, checked against their checksum.
pub fn decode(bytes: &[u8]) -> Result<SessionSnapshot, Unreadable> {
    if bytes.len() < HEADER {
        return Err(if bytes.starts_with(MAGIC) || MAGIC.starts_with(bytes) {
            Unreadable::TooShort(bytes.len())
        } else {
            Unreadable::Foreign
        });
    }
    let version = version_of(bytes).ok_or(Unreadable::Foreign)?;
    if version != FORMAT_VERSION {
        return Err(Unreadable::Version(version));
    }
    let (sum, payload) = bytes[MAGIC.len() + 4..].split_at(32);
    if digest(&SHA256, payload).as_ref() != sum {
        return Err(Unreadable::Checksum);
    }
    decode_payload(payload)
}

/// The CBOR part alone (for the fuzz target, which cannot forge checksums).
pub fn decode_payload(payload: &[u8]) -> Result<SessionSnapshot, Unreadable> {
    let snapshot: SessionSnapshot =
        ciborium::from_reader(payload).map_err(|e| Unreadable::Payload(e.to_string()))?;
    if snapshot.version != FORMAT_VERSION {
        return Err(Unreadable::Version(snapshot.version));
    }
    Ok(snapshot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::controller_session::tests::stepped;
    use skyhold_control::ControllerKind;

    #[test]
    fn every_kind_round_trips_bit_for_bit() {
        for kind in ControllerKind::ALL {
            let snapshot = stepped(kind, 40).snapshot();
            let bytes = encode(&snapshot);
            let back = decode(&bytes).unwrap();
            assert_eq!(back.controller, snapshot.controller, "{kind}");
            assert_eq!(back.last, snapshot.last, "{kind}");
            assert_eq!(encode(&back), bytes, "{kind}");
        }
    }

    #[test]
    fn damage_is_named() {
        let bytes = encode(&stepped(ControllerKind::Composite, 3).snapshot());
        assert_eq!(decode(&bytes[..10]).unwrap_err(), Unreadable::TooShort(10));
        assert_eq!(
            decode(b"{\"json\": true}").unwrap_err(),
            Unreadable::Foreign
        );
        let mut flipped = bytes.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert_eq!(decode(&flipped).unwrap_err(), Unreadable::Checksum);
        let mut newer = bytes.clone();
        newer[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        assert!(decode(&newer).unwrap_err().is_version());
        assert!(matches!(
            decode(&seal(b"\x01\x02")),
            Err(Unreadable::Payload(_))
        ));
    }
}
