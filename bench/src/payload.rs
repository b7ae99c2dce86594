//! The messages of the benchmark: a 32-byte [`Header`] followed by payload bytes.
//!
//! iceoryx2 needs one Rust type per size (the sample lives in shared memory and is never
//! built on the stack: the sender loans it uninitialised and writes it in place). Sockets use
//! the same layout as bytes, behind an 8-byte little-endian length prefix.

use std::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;

/// Bytes of [`Header`] at the start of every message (the payload size includes them).
pub const HEADER_BYTES: usize = 32;

/// Distance between the bytes a receiver reads: one per cache line, so that every line of the
/// payload is pulled into the reader's cache.
pub const TOUCH_STRIDE: usize = 64;

/// The start of every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("pegsim::bench::Header")]
pub struct Header {
    /// Sequence number of the exchange.
    pub seq: u64,
    /// `CLOCK_MONOTONIC` (ns) when the sender handed the ping to the transport.
    pub t_send: u64,
    /// `CLOCK_MONOTONIC` (ns) when the receiver had the ping (on the pong only).
    pub t_recv: u64,
    /// `CLOCK_MONOTONIC` (ns) when the receiver had read the ping's payload (on the pong only).
    pub t_read: u64,
}

impl Header {
    /// The header as little-endian bytes (the socket encoding).
    pub fn to_bytes(&self) -> [u8; HEADER_BYTES] {
        let mut b = [0u8; HEADER_BYTES];
        for (i, v) in [self.seq, self.t_send, self.t_recv, self.t_read]
            .into_iter()
            .enumerate()
        {
            b[i * 8..i * 8 + 8].copy_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// Decode [`Header::to_bytes`]; `b` must hold at least [`HEADER_BYTES`].
    pub fn from_bytes(b: &[u8]) -> Header {
        let word = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&b[i * 8..i * 8 + 8]);
            u64::from_le_bytes(w)
        };
        Header {
            seq: word(0),
            t_send: word(1),
            t_recv: word(2),
            t_read: word(3),
        }
    }
}

/// Write the whole of `data` (what a real producer does with its message).
#[inline]
pub fn fill(data: &mut [u8], byte: u8) {
    data.fill(byte);
}

/// Read `data` as a consumer would: sum one byte of every cache line. The sum is passed
/// through `black_box` so that the reads cannot be optimised away.
#[inline]
pub fn touch(data: &[u8]) -> u64 {
    let mut sum = 0u64;
    let mut i = 0;
    while i < data.len() {
        sum = sum.wrapping_add(u64::from(data[i]));
        i += TOUCH_STRIDE;
    }
    std::hint::black_box(sum)
}

/// A message type that iceoryx2 can carry: `#[repr(C)]`, a [`Header`] first, then bytes.
///
/// # Safety
/// Implementors must be `#[repr(C)]` structs whose first field is a [`Header`] and whose
/// only other field is `data: [u8; SIZE - HEADER_BYTES]`; the raw-pointer helpers rely on it.
pub unsafe trait Message: ZeroCopySend + Debug + Send + 'static {
    /// Size of the message in bytes, header included.
    const SIZE: usize;

    /// The header of a received message.
    fn header(&self) -> &Header;

    /// The bytes after the header.
    fn data(&self) -> &[u8];

    /// Write the whole payload (everything after the header) of an uninitialised message.
    ///
    /// # Safety
    /// `p` must point to writable memory for one `Self`.
    unsafe fn fill_in_place(p: *mut Self, byte: u8) {
        // SAFETY: the trait's contract puts `SIZE - HEADER_BYTES` bytes after the header.
        unsafe {
            std::ptr::write_bytes(
                p.cast::<u8>().add(HEADER_BYTES),
                byte,
                Self::SIZE - HEADER_BYTES,
            )
        }
    }

    /// Write the header of a message in place.
    ///
    /// # Safety
    /// `p` must point to writable memory for one `Self`.
    unsafe fn write_header(p: *mut Self, h: Header) {
        // SAFETY: the header is the first field of a `#[repr(C)]` struct.
        unsafe { p.cast::<Header>().write(h) }
    }
}

macro_rules! messages {
    ($($(#[$doc:meta])* $name:ident = $size:expr, $type_name:literal;)*) => {
        $(
            $(#[$doc])*
            #[repr(C)]
            #[derive(Debug, ZeroCopySend)]
            #[type_name($type_name)]
            pub struct $name {
                /// Sequence number and timestamps.
                pub header: Header,
                /// The payload proper.
                pub data: [u8; $size - HEADER_BYTES],
            }

            // SAFETY: `#[repr(C)]`, header first, then `SIZE - HEADER_BYTES` bytes.
            unsafe impl Message for $name {
                const SIZE: usize = $size;
                fn header(&self) -> &Header {
                    &self.header
                }
                fn data(&self) -> &[u8] {
                    &self.data
                }
            }

            const _: () = assert!(std::mem::size_of::<$name>() == $size);
        )*
    };
}

messages! {
    /// The acknowledgement of a one-way ping: a header only.
    Ack = HEADER_BYTES, "pegsim::bench::Ack";
    /// A 64-byte message.
    Payload64 = 64, "pegsim::bench::Payload64";
    /// A 256-byte message.
    Payload256 = 256, "pegsim::bench::Payload256";
    /// A 1 KiB message.
    Payload1K = 1024, "pegsim::bench::Payload1K";
    /// A 4 KiB message.
    Payload4K = 4 << 10, "pegsim::bench::Payload4K";
    /// A 16 KiB message.
    Payload16K = 16 << 10, "pegsim::bench::Payload16K";
    /// A 64 KiB message.
    Payload64K = 64 << 10, "pegsim::bench::Payload64K";
    /// A 256 KiB message.
    Payload256K = 256 << 10, "pegsim::bench::Payload256K";
    /// A 1 MiB message.
    Payload1M = 1 << 20, "pegsim::bench::Payload1M";
    /// A 4 MiB message.
    Payload4M = 4 << 20, "pegsim::bench::Payload4M";
}

/// The payload sizes (bytes, header included) the iceoryx2 transport supports; the socket
/// transports take any size of at least [`HEADER_BYTES`].
pub const ICEORYX2_PAYLOADS: &[usize] = &[
    64,
    256,
    1024,
    4 << 10,
    16 << 10,
    64 << 10,
    256 << 10,
    1 << 20,
    4 << 20,
];

/// Call `$body` with the type alias `$P` bound to the message type of `$size` bytes; the
/// `$otherwise` expression if there is none.
macro_rules! with_payload {
    ($size:expr, $P:ident => $body:expr, _ => $otherwise:expr) => {
        match $size {
            64 => {
                type $P = $crate::payload::Payload64;
                $body
            }
            256 => {
                type $P = $crate::payload::Payload256;
                $body
            }
            1024 => {
                type $P = $crate::payload::Payload1K;
                $body
            }
            4096 => {
                type $P = $crate::payload::Payload4K;
                $body
            }
            16384 => {
                type $P = $crate::payload::Payload16K;
                $body
            }
            65536 => {
                type $P = $crate::payload::Payload64K;
                $body
            }
            262144 => {
                type $P = $crate::payload::Payload256K;
                $body
            }
            1048576 => {
                type $P = $crate::payload::Payload1M;
                $body
            }
            4194304 => {
                type $P = $crate::payload::Payload4M;
                $body
            }
            _ => $otherwise,
        }
    };
}
pub(crate) use with_payload;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_round_trips_through_bytes() {
        let h = Header {
            seq: 7,
            t_send: u64::MAX - 3,
            t_recv: 42,
            t_read: 1 << 40,
        };
        assert_eq!(Header::from_bytes(&h.to_bytes()), h);
    }

    #[test]
    fn every_supported_size_has_a_type() {
        for &size in ICEORYX2_PAYLOADS {
            let got = with_payload!(size, P => <P as Message>::SIZE, _ => 0);
            assert_eq!(got, size);
        }
        assert_eq!(
            with_payload!(100usize, P => <P as Message>::SIZE, _ => 0),
            0
        );
    }

    #[test]
    fn touch_reads_one_byte_per_line() {
        let mut d = vec![0u8; 256];
        fill(&mut d, 1);
        assert_eq!(touch(&d), 4);
    }
}
