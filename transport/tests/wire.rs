//! The bytes of every message the uds transport sends (and iceoryx2 puts in shared memory):
//! the size of each message and the exact bytes of one value of each, against committed golden
//! files, so that a change of layout (a field moved, a type widened, padding) fails here first.
//!
//! A golden file lists the runs of non-zero bytes as `offset: hex` (the messages are mostly
//! zeros: 1 KiB memory blocks). After a deliberate layout change (and a new PROTOCOL_VERSION),
//! regenerate with `PEGSIM_BLESS=1 cargo test -p pegsim-transport --test wire`.

use std::path::PathBuf;

use pegsim_interfaces::{
    common::Pose, GateKnowledge, Observation, RobotParams, SeenRobot, TeamMessage, TeamState,
    WheelCommand,
};
use pegsim_transport::uds::Wire;

/// The runs of non-zero bytes of `bytes`, one `offset: hex` line each.
fn sparse_hex(bytes: &[u8]) -> String {
    let mut out = format!("{} bytes\n", bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == 0 {
            i += 1;
            continue;
        }
        let start = i;
        while i < bytes.len() && bytes[i] != 0 {
            i += 1;
        }
        let hex: String = bytes[start..i].iter().map(|b| format!("{b:02x}")).collect();
        out.push_str(&format!("{start}: {hex}\n"));
    }
    out
}

fn check_golden<T: Wire>(name: &str, value: &T, size: usize) {
    assert_eq!(std::mem::size_of::<T>(), size, "{name}: size changed");
    let got = sparse_hex(value.as_bytes());
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{name}.txt"));
    if std::env::var_os("PEGSIM_BLESS").is_some() {
        std::fs::write(&path, &got).expect("write golden file");
        return;
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (PEGSIM_BLESS=1 writes it)", path.display()));
    assert_eq!(got, want, "{name}: bytes differ from {}", path.display());
}

fn pose(k: f64) -> Pose {
    Pose {
        x: 1.5 * k,
        y: -2.25 * k,
        heading: 0.125 * k,
    }
}

#[test]
fn wheel_command_bytes() {
    let mut cmd = WheelCommand {
        agent: 2,
        phase: 1,
        role: 3,
        tick: 0x0102_0304_0506_0708,
        left: 0.5,
        right: -0.75,
        sensor_sum: 0xdead_beef,
        obs_received_ns: 11,
        sensor_done_ns: 12,
        sent_ns: 13,
        cpu_ns: 14,
        ..WheelCommand::default()
    };
    cmd.memory[0] = 0xaa;
    cmd.memory[1023] = 0xbb;
    check_golden("wheel_command", &cmd, 1096);
}

#[test]
fn team_message_bytes() {
    let mut msg = TeamMessage {
        from: 3,
        tick: 77,
        pose: pose(1.0),
        sent_ns: 99,
        ..TeamMessage::default()
    };
    msg.payload[0] = 1;
    msg.payload[767] = 2;
    check_golden("team_message", &msg, 816);
}

#[test]
fn team_state_bytes() {
    let mut state = TeamState {
        alive: [1, 0, 1],
        valid: 1,
        tick: 78,
        gathered_ns: 5,
        sent_ns: 6,
        cpu_ns: 7,
        ..TeamState::default()
    };
    for (i, m) in state.messages.iter_mut().enumerate() {
        m.from = i as u8 + 1;
        m.tick = 77;
        m.pose = pose(i as f64 + 1.0);
    }
    check_golden("team_state", &state, 2488);
}

#[test]
fn observation_bytes() {
    let mut obs = Observation {
        agent: 1,
        variant: 2,
        strategy: 3,
        tick: 42,
        time: 0.42,
        seed: 7,
        params: RobotParams {
            radius: 0.1,
            axle: 0.2,
            max_speed: 0.3,
            sensing_range: 1.5,
            dt: 0.01,
            capture_epsilon: 0.05,
        },
        pose: pose(2.0),
        wheels: [0.25, -0.25],
        gate_visible: 1,
        gate_seen: [[1.0, 2.0], [3.0, 4.0]],
        gate: GateKnowledge {
            known: 1,
            o1: [5.0, 6.0],
            o2: [7.0, 8.0],
            theta1: 0.5,
            theta2: 1.5,
            ..GateKnowledge::default()
        },
        sensor_bytes: 65_536,
        sent_ns: 123,
        ..Observation::default()
    };
    obs.robots[0] = SeenRobot {
        present: 1,
        index: 2,
        pose: pose(3.0),
        ..SeenRobot::default()
    };
    obs.beams[5] = 0.75;
    obs.room = pegsim_interfaces::RoomKnowledge::of(&[[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]]);
    obs.memory[10] = 0xcc;
    check_golden("observation", &obs, 2000);
}

#[test]
fn a_message_survives_a_socket_whole() {
    use std::os::unix::net::UnixStream;
    let (a, b) = UnixStream::pair().expect("socket pair");
    let mut tx = pegsim_transport::uds::Conn::from_stream(a, "a").expect("conn");
    let mut rx = pegsim_transport::uds::Conn::from_stream(b, "b").expect("conn");
    let cmd = WheelCommand {
        tick: 9,
        left: f64::MIN_POSITIVE,
        ..WheelCommand::default()
    };
    tx.send(&cmd).expect("send");
    drop(tx);
    assert_eq!(rx.recv::<WheelCommand>().expect("recv"), Some(cmd));
    assert_eq!(rx.recv::<WheelCommand>().expect("eof"), None);
}
