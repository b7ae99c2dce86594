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
    /// The value could not be encoded (bincode's error is the source).
    #[error("encode failed: {0}")]
    Encode(#[source] bincode::error::EncodeError),
    /// The bytes are not a valid encoding of the expected type (bincode's error is the source).
    #[error("decode failed: {0}")]
    Decode(#[source] bincode::error::DecodeError),
    /// A whole value was decoded, but bytes are left after it.
    #[error("decode failed: {0} trailing bytes after the value")]
    TrailingBytes(usize),
    /// A fixed-size block shorter than its two-byte length prefix.
    #[error("decode failed: block of {0} B is shorter than its length prefix")]
    ShortBlock(usize),
    /// A block whose length prefix points past its end.
    #[error("decode failed: length prefix {len} exceeds the block of {capacity} B")]
    LengthPastBlock {
        /// The length the prefix claims.
        len: usize,
        /// Bytes after the prefix.
        capacity: usize,
    },
    /// The encoding does not fit in the fixed-size block.
    #[error("encoded size {size} B does not fit in a block of {capacity} B")]
    TooLarge {
        /// Bytes needed, length prefix included.
        size: usize,
        /// Bytes available.
        capacity: usize,
    },
}

/// Most bytes one decode may claim for its strings and collections. Without a limit, a length
/// prefix from damaged bytes made bincode allocate it up front: `capacity overflow` panics, or
/// an abort for a huge but valid size (found by `services/world/tests/fuzz.rs`). The largest
/// legitimate value is a recording frame (at most 16 MiB); the limit does not change the
/// encoding.
pub const DECODE_LIMIT_BYTES: usize = 64 * 1024 * 1024;

type Config = bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<DECODE_LIMIT_BYTES>,
>;

fn config() -> Config {
    bincode::config::standard().with_limit::<DECODE_LIMIT_BYTES>()
}

/// Encode a value into bytes.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CodecError> {
    bincode::serde::encode_to_vec(value, config()).map_err(CodecError::Encode)
}

/// Decode a value from bytes; trailing bytes are an error.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CodecError> {
    let (value, used) =
        bincode::serde::decode_from_slice(bytes, config()).map_err(CodecError::Decode)?;
    if used != bytes.len() {
        return Err(CodecError::TrailingBytes(bytes.len() - used));
    }
    Ok(value)
}

/// Encode a value into a fixed-size block (length prefix, bytes, zero fill). On an error the
/// block is left empty (all zero), whatever it held before.
///
/// The value is encoded straight into the block (no intermediate buffer: agents write two
/// blocks every tick); only a value that does not fit is encoded again, to say how big it is.
pub fn encode_block<T: Serialize>(value: &T, block: &mut [u8]) -> Result<(), CodecError> {
    let written = encode_block_or_garbage(value, block);
    if written.is_err() {
        block.fill(0);
    }
    written
}

/// [`encode_block`], but an error may leave part of an encoding in the block.
fn encode_block_or_garbage<T: Serialize>(value: &T, block: &mut [u8]) -> Result<(), CodecError> {
    let capacity = block.len();
    let too_large = |value: &T| match encode(value) {
        Ok(bytes) => CodecError::TooLarge {
            size: bytes.len() + 2,
            capacity,
        },
        Err(e) => e,
    };
    let Some(body) = block.get_mut(2..) else {
        return Err(too_large(value));
    };
    let len = match bincode::serde::encode_into_slice(value, &mut *body, config()) {
        Ok(len) => len,
        Err(bincode::error::EncodeError::UnexpectedEnd) => return Err(too_large(value)),
        Err(e) => return Err(CodecError::Encode(e)),
    };
    if len > u16::MAX as usize {
        return Err(CodecError::TooLarge {
            size: len + 2,
            capacity,
        });
    }
    body[len..].fill(0);
    block[..2].copy_from_slice(&(len as u16).to_le_bytes());
    Ok(())
}

/// Decode a block written by [`encode_block`]; `Ok(None)` for an empty block.
pub fn decode_block<T: DeserializeOwned>(block: &[u8]) -> Result<Option<T>, CodecError> {
    if block.len() < 2 {
        return Err(CodecError::ShortBlock(block.len()));
    }
    let len = u16::from_le_bytes([block[0], block[1]]) as usize;
    if len == 0 {
        return Ok(None);
    }
    let body = block.get(2..2 + len).ok_or(CodecError::LengthPastBlock {
        len,
        capacity: block.len() - 2,
    })?;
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
    fn block_holds_the_same_bytes_as_encode() {
        let value = Sample {
            a: 70_000,
            b: vec![0.25, -3.0, 1e300],
            c: "xyz".into(),
        };
        let bytes = encode(&value).expect("encode");
        let mut block = [0xaau8; 64];
        encode_block(&value, &mut block).expect("fits");
        assert_eq!(block[..2], (bytes.len() as u16).to_le_bytes());
        assert_eq!(block[2..2 + bytes.len()], bytes[..]);
        assert!(block[2 + bytes.len()..].iter().all(|&b| b == 0));
    }

    #[test]
    fn block_too_small_is_refused() {
        let value = Sample {
            a: 7,
            b: vec![0.0; 20],
            c: String::new(),
        };
        let mut block = [0x5au8; 16];
        let size = encode(&value).expect("encode").len() + 2;
        assert!(matches!(
            encode_block(&value, &mut block),
            Err(CodecError::TooLarge { size: s, capacity: 16 }) if s == size
        ));
        assert_eq!(block, [0u8; 16], "a failed encode leaves the block empty");
        assert!(matches!(
            encode_block(&value, &mut [0u8; 1]),
            Err(CodecError::TooLarge { capacity: 1, .. })
        ));
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        let mut block = [0xffu8; 32];
        block[0] = 200; // length beyond the block
        assert!(matches!(
            decode_block::<Sample>(&block),
            Err(CodecError::LengthPastBlock {
                len: 0xff_c8,
                capacity: 30
            })
        ));
        assert!(matches!(
            decode_block::<Sample>(&[1]),
            Err(CodecError::ShortBlock(1))
        ));
        let err = decode::<Sample>(&[1, 2, 3]).expect_err("too short for a Sample");
        assert!(matches!(err, CodecError::Decode(_)), "{err}");
        assert!(
            std::error::Error::source(&err).is_some(),
            "bincode's error is kept as the source"
        );
        // A string claiming 2^60 bytes: refused by the limit before anything is allocated
        // (it panicked with `capacity overflow`).
        let mut huge = vec![253u8];
        huge.extend((1u64 << 60).to_le_bytes());
        assert!(matches!(
            decode::<String>(&huge),
            Err(CodecError::Decode(_))
        ));
        let mut long = encode(&7u32).expect("encode");
        long.extend([0, 0]);
        assert!(matches!(
            decode::<u32>(&long),
            Err(CodecError::TrailingBytes(2))
        ));
    }
}
