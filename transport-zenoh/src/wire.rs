//! The payload of every pegsim message over Zenoh: the message's own bytes, exactly as
//! docs/layouts.md tables them (little-endian, the `#[repr(C)]` struct's layout, padding zero),
//! so that a client in another language reads it with the same tables as iceoryx2's shared
//! memory. A receiver checks the size, then the `version` field (the first 4 bytes of every
//! message), and refuses a payload that differs without reading the rest of it.
//!
//! The messages deriving zerocopy's `IntoBytes`/`FromBytes` (no padding, every bit pattern a
//! value) travel as their bytes directly. `GroundTruth` has 6 bytes of padding after
//! `reserved`, so it cannot derive `IntoBytes`; it is written and read field by field at the
//! offsets `offset_of!` gives, which is the same layout with the padding zeroed.
//!
//! The one payload of variable size is the synthetic sensor frame (`--sensor-bytes`): a
//! [`FRAME_HEADER`]-byte header (version, robot index, tick) and the frame's 8-byte words
//! ([`encode_frame`], [`decode_frame`]); its receiver checks the header's version and that
//! the words are whole.

use std::mem::{offset_of, size_of};

use pegsim_interfaces::{
    GroundTruth, Observation, Pose, TeamMessage, TeamState, WheelCommand, PROTOCOL_VERSION,
};
use zerocopy::{FromBytes, FromZeros, IntoBytes};

// The tables of docs/layouts.md are little-endian; a big-endian host would send other bytes.
#[cfg(target_endian = "big")]
compile_error!("pegsim's wire layout is little-endian; this host is big-endian");

/// A protocol message that can travel over Zenoh.
pub trait Message: Copy + Send + Sync + 'static {
    /// The message's type name, as iceoryx2 and docs/layouts.md give it (`pegsim::Observation`).
    const TYPE_NAME: &'static str;
    /// Its size in bytes (docs/layouts.md's total).
    const SIZE: usize = size_of::<Self>();
    /// The protocol version the message carries.
    fn version(&self) -> u32;
    /// Its bytes: exactly [`Message::SIZE`] of them.
    fn to_wire(&self) -> Vec<u8>;
    /// The message from exactly [`Message::SIZE`] bytes (checked by [`decode`] beforehand).
    fn from_wire(bytes: &[u8]) -> Self;
}

/// Why a payload was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The payload's size is not the message's.
    Size,
    /// The payload's `version` is not [`PROTOCOL_VERSION`].
    Version,
    /// A sensor frame's payload is not a [`FRAME_HEADER`]-byte header and whole 8-byte words.
    FrameLength,
}

/// A payload that is not a message of this protocol: refused, never read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct RefusedMessage {
    /// The message type expected on the key (`pegsim::WheelCommand`).
    pub message: &'static str,
    /// The key expression it came on.
    pub key: String,
    /// The payload's size in bytes.
    pub size: usize,
    /// The payload's first 4 bytes as a little-endian `u32` (the `version` of every message),
    /// when it has them.
    pub version: Option<u32>,
    /// The expected size.
    pub expected_size: usize,
    /// The expected version.
    pub expected_version: u32,
    /// Which check failed (size first).
    pub why: Refusal,
}

impl std::fmt::Display for RefusedMessage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let version = self
            .version
            .map_or_else(|| "unreadable".to_string(), |v| v.to_string());
        let why = match self.why {
            Refusal::Size => "wrong size",
            Refusal::Version => "wrong protocol version",
            Refusal::FrameLength => {
                return write!(
                    f,
                    "refused a {} on {}: {} bytes, version {version} (this process reads a \
                     {FRAME_HEADER}-byte header and whole 8-byte words, version {}); wrong size",
                    self.message, self.key, self.size, self.expected_version
                );
            }
        };
        write!(
            f,
            "refused a {} on {}: {} bytes, version {version} (this process reads {} bytes, \
             version {}); {why}",
            self.message, self.key, self.size, self.expected_size, self.expected_version
        )
    }
}

/// The message in `bytes`, received on `key`, or the reason it was refused.
pub fn decode<T: Message>(key: &str, bytes: &[u8]) -> Result<T, RefusedMessage> {
    let version = bytes
        .get(..4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let refuse = |why| RefusedMessage {
        message: T::TYPE_NAME,
        key: key.to_string(),
        size: bytes.len(),
        version,
        expected_size: T::SIZE,
        expected_version: PROTOCOL_VERSION,
        why,
    };
    if bytes.len() != T::SIZE {
        return Err(refuse(Refusal::Size));
    }
    if version != Some(PROTOCOL_VERSION) {
        return Err(refuse(Refusal::Version));
    }
    Ok(T::from_wire(bytes))
}

/// What a sample may carry as its Zenoh attachment ([`crate::Publisher::put_attached`]): one
/// message, or a [`Pair`] of them, in their bytes' form, checked as [`decode`] checks a payload.
pub trait Attachment: Sized + Send + 'static {
    /// Its bytes.
    fn attachment_bytes(&self) -> Vec<u8>;
    /// It, from the attachment's `bytes` of a sample received on `key`, or why it was refused.
    fn from_attachment(key: &str, bytes: &[u8]) -> Result<Self, RefusedMessage>;
}

impl<M: Message> Attachment for M {
    fn attachment_bytes(&self) -> Vec<u8> {
        self.to_wire()
    }
    fn from_attachment(key: &str, bytes: &[u8]) -> Result<Self, RefusedMessage> {
        decode(key, bytes)
    }
}

/// A message and, if there is one, a second after it: `A`'s bytes, then `B`'s or nothing (a
/// pursuer's command carries its team message and the team state it decided on, which it does
/// not have at the first tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair<A, B>(pub A, pub Option<B>);

impl<A: Message, B: Message> Attachment for Pair<A, B> {
    fn attachment_bytes(&self) -> Vec<u8> {
        let mut bytes = self.0.to_wire();
        if let Some(b) = &self.1 {
            bytes.extend_from_slice(&b.to_wire());
        }
        bytes
    }
    fn from_attachment(key: &str, bytes: &[u8]) -> Result<Self, RefusedMessage> {
        // Fewer bytes than an `A`: all of them go to `A`'s check, which names the size.
        let (first, rest) = bytes.split_at(A::SIZE.min(bytes.len()));
        let a = decode::<A>(key, first)?;
        let b = (!rest.is_empty())
            .then(|| decode::<B>(key, rest))
            .transpose()?;
        Ok(Pair(a, b))
    }
}

/// A sensor frame's header size: `version` (u32), `agent` (u8), 3 zero bytes, `tick` (u64).
pub const FRAME_HEADER: usize = 16;

/// The type name of a sensor frame on the wire (it is not a fixed-size [`Message`]).
pub const FRAME_TYPE_NAME: &str = "pegsim::SensorFrame";

/// A sensor frame read off the wire: its header's fields and its words, not yet summed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameOnWire<'a> {
    /// The robot index the world wrote it for.
    pub agent: u8,
    /// The tick it belongs to.
    pub tick: u64,
    /// The frame: whole little-endian 64-bit words.
    pub words: &'a [u8],
}

/// The payload of agent `agent`'s sensor frame of `tick`: the header, then `frame_bytes`
/// bytes that `fill` writes (every one of them; the buffer starts zeroed).
pub fn encode_frame(
    agent: u8,
    tick: u64,
    frame_bytes: usize,
    fill: impl FnOnce(&mut [u8]),
) -> Vec<u8> {
    let mut payload = vec![0u8; FRAME_HEADER + frame_bytes];
    payload[..4].copy_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    payload[4] = agent;
    payload[8..16].copy_from_slice(&tick.to_le_bytes());
    fill(&mut payload[FRAME_HEADER..]);
    payload
}

/// The sensor frame in `bytes`, received on `key`, or why it was refused: a payload shorter
/// than the header or whose frame is not whole 8-byte words ([`Refusal::FrameLength`]), or of
/// another protocol version. The words are not read here (the agent sums them when it reads
/// the frame).
pub fn decode_frame<'a>(key: &str, bytes: &'a [u8]) -> Result<FrameOnWire<'a>, RefusedMessage> {
    let version = bytes
        .get(..4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let refuse = |why| RefusedMessage {
        message: FRAME_TYPE_NAME,
        key: key.to_string(),
        size: bytes.len(),
        version,
        expected_size: FRAME_HEADER,
        expected_version: PROTOCOL_VERSION,
        why,
    };
    if bytes.len() < FRAME_HEADER || !(bytes.len() - FRAME_HEADER).is_multiple_of(8) {
        return Err(refuse(Refusal::FrameLength));
    }
    if version != Some(PROTOCOL_VERSION) {
        return Err(refuse(Refusal::Version));
    }
    let mut tick = [0u8; 8];
    tick.copy_from_slice(&bytes[8..16]);
    Ok(FrameOnWire {
        agent: bytes[4],
        tick: u64::from_le_bytes(tick),
        words: &bytes[FRAME_HEADER..],
    })
}

/// Messages without padding: their bytes are the payload.
macro_rules! plain_message {
    ($($ty:ty => $name:literal),+ $(,)?) => {$(
        impl Message for $ty {
            const TYPE_NAME: &'static str = $name;
            fn version(&self) -> u32 {
                self.version
            }
            fn to_wire(&self) -> Vec<u8> {
                self.as_bytes().to_vec()
            }
            fn from_wire(bytes: &[u8]) -> Self {
                // `decode` checked the length; zerocopy copies into an aligned value.
                <$ty>::read_from_bytes(bytes).unwrap_or_else(|_| <$ty>::new_zeroed())
            }
        }
    )+};
}

plain_message! {
    Observation => "pegsim::Observation",
    WheelCommand => "pegsim::WheelCommand",
    TeamMessage => "pegsim::TeamMessage",
    TeamState => "pegsim::TeamState",
}

/// Writes little-endian fields at fixed offsets of a message buffer.
struct Writer<'a>(&'a mut [u8]);

impl Writer<'_> {
    fn put(&mut self, offset: usize, bytes: &[u8]) {
        self.0[offset..offset + bytes.len()].copy_from_slice(bytes);
    }
    fn f64s(&mut self, offset: usize, values: impl IntoIterator<Item = f64>) {
        for (i, v) in values.into_iter().enumerate() {
            self.put(offset + 8 * i, &v.to_le_bytes());
        }
    }
}

/// Reads little-endian fields at fixed offsets of a message buffer of the right size.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&self, offset: usize) -> [u8; N] {
        let mut out = [0; N];
        out.copy_from_slice(&self.0[offset..offset + N]);
        out
    }
    fn f64(&self, offset: usize) -> f64 {
        f64::from_le_bytes(self.take(offset))
    }
    fn pairs<const N: usize>(&self, offset: usize) -> [[f64; 2]; N] {
        std::array::from_fn(|i| [self.f64(offset + 16 * i), self.f64(offset + 16 * i + 8)])
    }
}

impl Message for GroundTruth {
    const TYPE_NAME: &'static str = "pegsim::GroundTruth";
    fn version(&self) -> u32 {
        self.version
    }

    fn to_wire(&self) -> Vec<u8> {
        let mut buf = vec![0u8; Self::SIZE];
        let mut w = Writer(&mut buf);
        w.put(
            offset_of!(GroundTruth, version),
            &self.version.to_le_bytes(),
        );
        w.put(offset_of!(GroundTruth, phase), &[self.phase]);
        w.put(offset_of!(GroundTruth, outcome), &[self.outcome]);
        w.put(offset_of!(GroundTruth, roles), &self.roles);
        w.put(offset_of!(GroundTruth, reserved), &[self.reserved]);
        w.put(offset_of!(GroundTruth, tick), &self.tick.to_le_bytes());
        w.f64s(offset_of!(GroundTruth, time), [self.time]);
        for (i, pose) in self.poses.iter().enumerate() {
            let at = offset_of!(GroundTruth, poses) + i * size_of::<Pose>();
            w.f64s(at + offset_of!(Pose, x), [pose.x]);
            w.f64s(at + offset_of!(Pose, y), [pose.y]);
            w.f64s(at + offset_of!(Pose, heading), [pose.heading]);
        }
        w.f64s(
            offset_of!(GroundTruth, wheels),
            self.wheels.iter().flatten().copied(),
        );
        w.f64s(offset_of!(GroundTruth, distances), self.distances);
        w.put(
            offset_of!(GroundTruth, room_vertices),
            &[self.room_vertices],
        );
        w.put(offset_of!(GroundTruth, reserved2), &self.reserved2);
        w.f64s(
            offset_of!(GroundTruth, room),
            self.room.iter().flatten().copied(),
        );
        w.f64s(
            offset_of!(GroundTruth, gate),
            self.gate.iter().flatten().copied(),
        );
        buf
    }

    fn from_wire(bytes: &[u8]) -> Self {
        let r = Reader(bytes);
        let byte = |offset: usize| r.take::<1>(offset)[0];
        GroundTruth {
            version: u32::from_le_bytes(r.take(offset_of!(GroundTruth, version))),
            phase: byte(offset_of!(GroundTruth, phase)),
            outcome: byte(offset_of!(GroundTruth, outcome)),
            roles: r.take(offset_of!(GroundTruth, roles)),
            reserved: byte(offset_of!(GroundTruth, reserved)),
            tick: u64::from_le_bytes(r.take(offset_of!(GroundTruth, tick))),
            time: r.f64(offset_of!(GroundTruth, time)),
            poses: std::array::from_fn(|i| {
                let at = offset_of!(GroundTruth, poses) + i * size_of::<Pose>();
                Pose {
                    x: r.f64(at + offset_of!(Pose, x)),
                    y: r.f64(at + offset_of!(Pose, y)),
                    heading: r.f64(at + offset_of!(Pose, heading)),
                }
            }),
            wheels: r.pairs(offset_of!(GroundTruth, wheels)),
            distances: std::array::from_fn(|i| r.f64(offset_of!(GroundTruth, distances) + 8 * i)),
            room_vertices: byte(offset_of!(GroundTruth, room_vertices)),
            reserved2: r.take(offset_of!(GroundTruth, reserved2)),
            room: r.pairs(offset_of!(GroundTruth, room)),
            gate: r.pairs(offset_of!(GroundTruth, gate)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_reads_back_and_a_torn_or_foreign_one_is_refused() {
        let payload = encode_frame(2, 0x0102_0304_0506_0708, 24, |b| b.fill(7));
        assert_eq!(payload.len(), FRAME_HEADER + 24);
        let frame = decode_frame("k", &payload).expect("a whole frame");
        assert_eq!((frame.agent, frame.tick), (2, 0x0102_0304_0506_0708));
        assert_eq!(frame.words, &[7u8; 24][..]);
        // An empty frame is a frame.
        assert!(decode_frame("k", &encode_frame(0, 1, 0, |_| ())).is_ok());
        for cut in [0, 3, FRAME_HEADER - 1, FRAME_HEADER + 5, payload.len() - 1] {
            let e = decode_frame("k", &payload[..cut]).expect_err("torn");
            assert_eq!(e.why, Refusal::FrameLength, "{cut} bytes");
            assert!(e.to_string().contains("16-byte header"), "{e}");
        }
        let mut other = payload.clone();
        other[..4].copy_from_slice(&(PROTOCOL_VERSION + 1).to_le_bytes());
        let e = decode_frame("k", &other).expect_err("another version");
        assert_eq!(e.why, Refusal::Version);
        assert_eq!(e.version, Some(PROTOCOL_VERSION + 1));
    }

    fn sample_truth() -> GroundTruth {
        let mut t = GroundTruth {
            version: PROTOCOL_VERSION,
            phase: 1,
            outcome: 2,
            roles: [1, 2, 3],
            tick: 0x0102_0304_0506_0708,
            time: 12.5,
            room_vertices: 5,
            ..GroundTruth::default()
        };
        for (i, p) in t.poses.iter_mut().enumerate() {
            *p = Pose {
                x: i as f64 + 0.25,
                y: -(i as f64),
                heading: 0.1 * i as f64,
            };
        }
        t.wheels[3] = [0.5, -0.75];
        t.distances = [1.0, 2.0, 3.0, 4.5];
        t.room[31] = [9.0, -9.0];
        t.gate = [[1.0, 2.0], [3.0, 4.0]];
        t
    }

    #[test]
    fn sizes_are_the_tables_totals() {
        // docs/layouts.md's totals (interfaces/tests/layouts.rs pins them to the code).
        assert_eq!(GroundTruth::SIZE, 776);
        assert_eq!(Observation::SIZE, 2000);
        assert_eq!(WheelCommand::SIZE, 1096);
        assert_eq!(TeamMessage::SIZE, 816);
        assert_eq!(TeamState::SIZE, 2488);
    }

    #[test]
    fn ground_truth_reads_back_and_sits_at_the_tables_offsets() {
        let t = sample_truth();
        let bytes = t.to_wire();
        assert_eq!(bytes.len(), 776);
        // A few fields at the offsets docs/layouts.md gives, little-endian.
        assert_eq!(bytes[0..4], PROTOCOL_VERSION.to_le_bytes());
        assert_eq!(bytes[4..10], [1, 2, 1, 2, 3, 0]);
        assert_eq!(bytes[10..16], [0; 6], "padding is zero");
        assert_eq!(bytes[16..24], 0x0102_0304_0506_0708u64.to_le_bytes());
        assert_eq!(bytes[24..32], 12.5f64.to_le_bytes());
        assert_eq!(bytes[32 + 24..32 + 32], 1.25f64.to_le_bytes(), "poses[1].x");
        assert_eq!(
            bytes[128 + 48..128 + 56],
            0.5f64.to_le_bytes(),
            "wheels[3][0]"
        );
        assert_eq!(bytes[224], 5, "room_vertices");
        assert_eq!(
            bytes[232 + 31 * 16..232 + 31 * 16 + 8],
            9.0f64.to_le_bytes()
        );
        assert_eq!(bytes[744 + 24..776], 4.0f64.to_le_bytes(), "gate[1][1]");
        let back: GroundTruth = decode("k", &bytes).expect("reads back");
        assert_eq!(back, t);
    }

    #[test]
    fn plain_messages_are_their_own_bytes() {
        let cmd = WheelCommand {
            agent: 2,
            tick: 7,
            left: 0.5,
            ..WheelCommand::default()
        };
        let bytes = cmd.to_wire();
        assert_eq!(bytes, cmd.as_bytes());
        assert_eq!(bytes[8..16], 7u64.to_le_bytes());
        assert_eq!(decode::<WheelCommand>("k", &bytes).expect("reads"), cmd);
    }

    #[test]
    fn another_size_or_version_is_refused_naming_both() {
        let mut bytes = Observation::default().to_wire();
        bytes[0..4].copy_from_slice(&(PROTOCOL_VERSION + 1).to_le_bytes());
        let e = decode::<Observation>("pegsim/r/obs/p1", &bytes).expect_err("version");
        assert_eq!(e.why, Refusal::Version);
        assert_eq!(e.version, Some(PROTOCOL_VERSION + 1));
        let text = e.to_string();
        for part in [
            "pegsim::Observation",
            "pegsim/r/obs/p1",
            "2000 bytes",
            "version 4",
        ] {
            assert!(text.contains(part), "{text}");
        }
        let short = &Observation::default().to_wire()[..1999];
        let e = decode::<Observation>("k", short).expect_err("size");
        assert_eq!((e.why, e.size, e.version), (Refusal::Size, 1999, Some(3)));
        let e = decode::<TeamState>("k", &[1, 2]).expect_err("tiny");
        assert_eq!((e.why, e.version), (Refusal::Size, None));
        assert!(e.to_string().contains("version unreadable"), "{e}");
    }

    #[test]
    fn a_pair_is_its_parts_bytes_and_each_part_is_checked() {
        let msg = TeamMessage {
            from: 1,
            tick: 9,
            ..TeamMessage::default()
        };
        let state = TeamState {
            tick: 8,
            valid: 1,
            ..TeamState::default()
        };
        let both = Pair(msg, Some(state));
        let bytes = both.attachment_bytes();
        assert_eq!(bytes.len(), TeamMessage::SIZE + TeamState::SIZE);
        assert_eq!(bytes[..TeamMessage::SIZE], msg.to_wire()[..]);
        type P = Pair<TeamMessage, TeamState>;
        assert_eq!(P::from_attachment("k", &bytes).expect("reads"), both);
        let alone = Pair(msg, None);
        assert_eq!(
            P::from_attachment("k", &alone.attachment_bytes()).expect("reads"),
            alone
        );
        // A second part of another size is refused as the second message.
        let e = P::from_attachment("k", &bytes[..bytes.len() - 8]).expect_err("short state");
        assert_eq!((e.why, e.message), (Refusal::Size, "pegsim::TeamState"));
        // A first part of another version, as the first.
        let mut foreign = bytes.clone();
        foreign[0..4].copy_from_slice(&(PROTOCOL_VERSION + 1).to_le_bytes());
        let e = P::from_attachment("k", &foreign).expect_err("version");
        assert_eq!(
            (e.why, e.message),
            (Refusal::Version, "pegsim::TeamMessage")
        );
        let e = P::from_attachment("k", &bytes[..10]).expect_err("tiny");
        assert_eq!((e.why, e.message), (Refusal::Size, "pegsim::TeamMessage"));
    }
}
