//! The one `encode`/`decode` pair: every serialised byte in pegsim (recordings, memory blocks,
//! team payloads) goes through here, so the format can move to another codec in one place.
//!
//! The codec is bincode 2 (serde), standard configuration. Fixed-size blocks (agent memory, team
//! payload) hold a little-endian u16 length followed by the encoded bytes; an all-zero block is
//! empty.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Why encoding or decoding failed.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// The value could not be encoded.
    #[error("encode failed: {0}")]
    Encode(String),
    /// The bytes are not a valid encoding of the expected type.
    #[error("decode failed: {0}")]
    Decode(String),
    /// The encoding does not fit in the fixed-size block.
    #[error("encoded size {size} B does not fit in a block of {capacity} B")]
    TooLarge {
        /// Bytes needed, length prefix included.
        size: usize,
        /// Bytes available.
        capacity: usize,
    },
}

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Encode a value into bytes.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CodecError> {
    bincode::serde::encode_to_vec(value, config()).map_err(|e| CodecError::Encode(e.to_string()))
}

/// Decode a value from bytes; trailing bytes are an error.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CodecError> {
    let (value, used) = bincode::serde::decode_from_slice(bytes, config())
        .map_err(|e| CodecError::Decode(e.to_string()))?;
    if used != bytes.len() {
        return Err(CodecError::Decode(format!(
            "{} trailing bytes after the value",
            bytes.len() - used
        )));
    }
    Ok(value)
}

/// Encode a value into a fixed-size block (length prefix, bytes, zero fill).
pub fn encode_block<T: Serialize>(value: &T, block: &mut [u8]) -> Result<(), CodecError> {
    let bytes = encode(value)?;
    let size = bytes.len() + 2;
    if size > block.len() || bytes.len() > u16::MAX as usize {
        return Err(CodecError::TooLarge {
            size,
            capacity: block.len(),
        });
    }
    block[..2].copy_from_slice(&(bytes.len() as u16).to_le_bytes());
    block[2..size].copy_from_slice(&bytes);
    block[size..].fill(0);
    Ok(())
}

/// Decode a block written by [`encode_block`]; `Ok(None)` for an empty block.
pub fn decode_block<T: DeserializeOwned>(block: &[u8]) -> Result<Option<T>, CodecError> {
    if block.len() < 2 {
        return Err(CodecError::Decode(
            "block shorter than its length prefix".into(),
        ));
    }
    let len = u16::from_le_bytes([block[0], block[1]]) as usize;
    if len == 0 {
        return Ok(None);
    }
    let body = block
        .get(2..2 + len)
        .ok_or_else(|| CodecError::Decode(format!("length prefix {len} exceeds the block")))?;
    decode(body).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Sample {
        a: u32,
        b: Vec<f64>,
        c: String,
    }

    #[test]
    fn golden_bytes_pin_the_wire_format() {
        // If this changes, recordings and memory blocks of older builds no longer read.
        let bytes = encode(&Sample {
            a: 300,
            b: vec![1.5],
            c: "hi".into(),
        })
        .expect("encode");
        assert_eq!(
            bytes,
            vec![251, 44, 1, 1, 0, 0, 0, 0, 0, 0, 248, 63, 2, b'h', b'i']
        );
    }

    #[test]
    fn block_round_trip_and_empty_block() {
        let value = Sample {
            a: 7,
            b: vec![0.25, -3.0],
            c: "x".into(),
        };
        let mut block = [0u8; 64];
        assert!(decode_block::<Sample>(&block).expect("empty").is_none());
        encode_block(&value, &mut block).expect("fits");
        assert_eq!(decode_block::<Sample>(&block).expect("decode"), Some(value));
    }

    #[test]
    fn block_too_small_is_refused() {
        let value = Sample {
            a: 7,
            b: vec![0.0; 20],
            c: String::new(),
        };
        let mut block = [0u8; 16];
        assert!(matches!(
            encode_block(&value, &mut block),
            Err(CodecError::TooLarge { .. })
        ));
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        let mut block = [0xffu8; 32];
        block[0] = 200; // length beyond the block
        assert!(decode_block::<Sample>(&block).is_err());
        assert!(decode::<Sample>(&[1, 2, 3]).is_err());
    }
}
