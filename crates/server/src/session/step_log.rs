//! The request log's record: the input of one accepted step, as a state
//! store keeps it between checkpoints. Steps are deterministic, so the
//! checkpoint plus these inputs, replayed in sequence order, is the
//! session's exact state.
//!
//! ```text
//! record version  u8 (1)
//! present         u8: bit 0 gyro, bit 1 airspeed, bit 2 reference_rates
//! dt, attitude (3), reference (3), then gyro (3), airspeed, reference_rates (3)
//!                 when present; f64 little-endian
//! ```
//!
//! 58 to 114 bytes; the sequence number is the store's key.

use nalgebra::Vector3;
use skyhold_control::StepInput;

const VERSION: u8 = 1;
const GYRO: u8 = 1;
const AIRSPEED: u8 = 2;
const RATES: u8 = 4;

/// The most bytes a record takes.
pub const MAX_RECORD: usize = 2 + 14 * 8;

fn put(out: &mut Vec<u8>, values: &[f64]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

pub fn encode(input: &StepInput, out: &mut Vec<u8>) {
    let present = input.gyro.map_or(0, |_| GYRO)
        | input.airspeed.map_or(0, |_| AIRSPEED)
        | input.reference_rates.map_or(0, |_| RATES);
    out.push(VERSION);
    out.push(present);
    put(out, &[input.dt]);
    put(out, input.attitude.as_slice());
    put(out, input.reference.as_slice());
    if let Some(g) = input.gyro {
        put(out, g.as_slice());
    }
    if let Some(a) = input.airspeed {
        put(out, &[a]);
    }
    if let Some(r) = input.reference_rates {
        put(out, r.as_slice());
    }
}

pub fn to_bytes(input: &StepInput) -> Vec<u8> {
    let mut out = Vec::with_capacity(MAX_RECORD);
    encode(input, &mut out);
    out
}

/// Why a record does not read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BadRecord {
    #[error("log record version {0} is not readable by this build")]
    Version(u8),
    #[error("log record of {0} bytes is cut short or too long")]
    Length(usize),
    #[error("log record flags {0:#04x} name parts this build does not know")]
    Flags(u8),
}

/// Reads f64s off the front of a record.
struct Reader<'a>(std::slice::ChunksExact<'a, u8>);

impl Reader<'_> {
    fn f64(&mut self) -> Option<f64> {
        self.0
            .next()
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    fn v3(&mut self) -> Option<Vector3<f64>> {
        Some(Vector3::new(self.f64()?, self.f64()?, self.f64()?))
    }
}

pub fn decode(bytes: &[u8]) -> Result<StepInput, BadRecord> {
    let [version, present, rest @ ..] = bytes else {
        return Err(BadRecord::Length(bytes.len()));
    };
    if *version != VERSION {
        return Err(BadRecord::Version(*version));
    }
    if present & !(GYRO | AIRSPEED | RATES) != 0 {
        return Err(BadRecord::Flags(*present));
    }
    let chunks = rest.chunks_exact(8);
    let cut = BadRecord::Length(bytes.len());
    if !chunks.remainder().is_empty() {
        return Err(cut);
    }
    let mut r = Reader(chunks);
    let mut read = || {
        let dt = r.f64()?;
        let attitude = r.v3()?;
        let reference = r.v3()?;
        let gyro = if present & GYRO != 0 {
            Some(r.v3()?)
        } else {
            None
        };
        let airspeed = if present & AIRSPEED != 0 {
            Some(r.f64()?)
        } else {
            None
        };
        let reference_rates = if present & RATES != 0 {
            Some(r.v3()?)
        } else {
            None
        };
        Some(StepInput {
            dt,
            attitude,
            gyro,
            airspeed,
            reference,
            reference_rates,
        })
    };
    let input = read().ok_or_else(|| cut.clone())?;
    if r.f64().is_some() {
        return Err(cut);
    }
    Ok(input)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_with_and_without_the_optional_parts_round_trip() {
        let v = Vector3::new;
        let full = StepInput {
            dt: 0.01,
            attitude: v(0.1, -0.2, 3.0),
            gyro: Some(v(0.01, 0.02, -0.03)),
            airspeed: Some(24.5),
            reference: v(0.2, 0.0, -0.1),
            reference_rates: Some(v(0.0, -0.0, 1e-300)),
        };
        let bare = StepInput {
            gyro: None,
            airspeed: None,
            reference_rates: None,
            ..full
        };
        for input in [full, bare] {
            let bytes = to_bytes(&input);
            assert!(bytes.len() <= MAX_RECORD);
            let back = decode(&bytes).unwrap();
            assert_eq!(format!("{back:?}"), format!("{input:?}"));
            assert!(decode(&bytes[..bytes.len() - 1]).is_err());
            let mut longer = bytes.clone();
            longer.extend_from_slice(&[0; 8]);
            assert!(decode(&longer).is_err());
        }
        assert_eq!(decode(&[9, 0]), Err(BadRecord::Version(9)));
        assert_eq!(decode(&[1, 8]), Err(BadRecord::Flags(8)));
    }
}
