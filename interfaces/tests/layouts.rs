//! The shared-memory layouts other languages read (docs/layouts.md) are the compiler's.
//!
//! For each documented message the table of fields (name, type, offset, size, and the padding
//! between them) is computed here with `offset_of!` and compared with the table in
//! docs/layouts.md, so the page cannot drift from the code. And each table's fingerprint is
//! pinned per protocol version: changing a layout without bumping
//! `pegsim_interfaces::PROTOCOL_VERSION` fails here, with the new fingerprint to pin for the
//! new version.

use std::mem::{offset_of, size_of, size_of_val};

use pegsim_interfaces::{
    GateKnowledge, GroundTruth, Observation, Pose, RobotParams, RoomKnowledge, SeenRobot,
    TeamMessage, TeamState, WheelCommand, PROTOCOL_VERSION,
};

/// (protocol version, message, fingerprint of its table). Add a line when the version is bumped.
const FINGERPRINTS: &[(u32, &str, u64)] = &[
    (3, "Pose", 0x3019_977e_746d_d373),
    (3, "GroundTruth", 0x7eab_c9fe_be38_6359),
    (3, "Observation", 0x697d_8295_e50a_0ec8),
    (3, "RobotParams", 0xd46e_b909_888d_e2c7),
    (3, "SeenRobot", 0x247d_cdfb_aa9a_5528),
    (3, "GateKnowledge", 0xbd20_762e_a311_fcb6),
    (3, "RoomKnowledge", 0x03b8_447c_badd_2f7f),
    (3, "WheelCommand", 0xdbf6_3afb_fd5d_8454),
    (3, "TeamMessage", 0x79bc_58a2_dacf_454b),
    (3, "TeamState", 0x9cb3_8f21_08b7_b8bc),
];

/// A field's type as the docs write it: Rust syntax without module paths
/// (`pegsim_interfaces::common::Pose` is written `Pose`).
fn type_name_of<T>(_: &T) -> String {
    let mut name = std::any::type_name::<T>().to_string();
    while let Some(at) = name.find("pegsim_interfaces::") {
        let module = at + "pegsim_interfaces::".len();
        let end = name[module..].find("::").map_or(module, |i| module + i + 2);
        name.replace_range(at..end, "");
    }
    name
}

/// Markdown rows `| field | type | offset | size |`, with a `(padding)` row for each gap the
/// compiler leaves, and a last row for the total size.
fn table(rows: &[(&str, String, usize, usize)], total: usize) -> String {
    let mut out = String::from("| field | type | offset | size |\n|---|---|---:|---:|\n");
    let mut at = 0;
    for (name, ty, offset, size) in rows {
        if *offset > at {
            out.push_str(&format!("| (padding) | | {at} | {} |\n", offset - at));
        }
        out.push_str(&format!("| `{name}` | `{ty}` | {offset} | {size} |\n"));
        at = offset + size;
    }
    if total > at {
        out.push_str(&format!("| (padding) | | {at} | {} |\n", total - at));
    }
    out.push_str(&format!("| **total** | | | {total} |\n"));
    out
}

macro_rules! layout {
    ($t:ident { $($field:ident),* $(,)? }) => {{
        let value = $t::default();
        let rows = vec![$(
            (
                stringify!($field),
                type_name_of(&value.$field),
                offset_of!($t, $field),
                size_of_val(&value.$field),
            )
        ),*];
        (stringify!($t), table(&rows, size_of::<$t>()))
    }};
}

fn tables() -> Vec<(&'static str, String)> {
    vec![
        layout!(Pose { x, y, heading }),
        layout!(GroundTruth {
            version,
            phase,
            outcome,
            roles,
            reserved,
            tick,
            time,
            poses,
            wheels,
            distances,
            room_vertices,
            reserved2,
            room,
            gate,
        }),
        layout!(Observation {
            version,
            agent,
            game_over,
            variant,
            strategy,
            tick,
            time,
            seed,
            params,
            pose,
            wheels,
            robots,
            beams,
            gate_visible,
            reserved2,
            gate_seen,
            gate,
            room,
            memory,
            sensor_bytes,
            sent_ns,
        }),
        layout!(RobotParams {
            radius,
            axle,
            max_speed,
            sensing_range,
            dt,
            capture_epsilon,
        }),
        layout!(SeenRobot {
            present,
            index,
            reserved,
            pose,
        }),
        layout!(GateKnowledge {
            known,
            reserved,
            o1,
            o2,
            theta1,
            theta2,
        }),
        layout!(RoomKnowledge {
            known,
            count,
            reserved,
            vertices,
        }),
        layout!(WheelCommand {
            version,
            agent,
            phase,
            role,
            reserved,
            tick,
            left,
            right,
            memory,
            sensor_sum,
            obs_received_ns,
            sensor_done_ns,
            sent_ns,
            cpu_ns,
        }),
        layout!(TeamMessage {
            version,
            from,
            reserved,
            tick,
            pose,
            payload,
            sent_ns,
        }),
        layout!(TeamState {
            version,
            alive,
            valid,
            tick,
            messages,
            gathered_ns,
            sent_ns,
            cpu_ns,
        }),
    ]
}

/// The messages that travel on a service of their own, with their size and alignment, which a
/// port in another language must match (iceoryx2 refuses a port of another size or alignment).
fn top_level_messages() -> [(&'static str, usize, usize); 5] {
    fn of<T>(name: &'static str) -> (&'static str, usize, usize) {
        (name, size_of::<T>(), std::mem::align_of::<T>())
    }
    [
        of::<GroundTruth>("GroundTruth"),
        of::<Observation>("Observation"),
        of::<WheelCommand>("WheelCommand"),
        of::<TeamMessage>("TeamMessage"),
        of::<TeamState>("TeamState"),
    ]
}

/// FNV-1a, 64 bits: stable across platforms and Rust versions.
fn fingerprint(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn docs() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/layouts.md");
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"))
}

/// Every problem of the page at once (a new message adds several tables), so that one run of the
/// test gives the whole section to paste.
#[test]
fn documented_tables_are_the_compilers() {
    let docs = docs();
    let mut problems = Vec::new();
    for (name, table) in tables() {
        let start = format!("<!-- layout {name} -->\n");
        let Some(begin) = docs.find(&start) else {
            problems.push(format!(
                "docs/layouts.md has no `<!-- layout {name} -->` section; it should read:\n\
                 {start}{table}<!-- /layout -->\n"
            ));
            continue;
        };
        let body = &docs[begin + start.len()..];
        let end = body.find("<!-- /layout -->").unwrap_or(body.len());
        if body[..end] != table {
            problems.push(format!(
                "docs/layouts.md's table of {name} differs from the code, whose table is:\n{table}"
            ));
        }
    }
    let prose = docs.split_whitespace().collect::<Vec<_>>().join(" ");
    for (name, size, align) in top_level_messages() {
        let sentence =
            format!("iceoryx2 type name `pegsim::{name}`, size {size}, alignment {align}");
        if !prose.contains(&sentence) {
            problems.push(format!("docs/layouts.md does not say `{sentence}`"));
        }
    }
    if !docs.contains(&format!("protocol version {PROTOCOL_VERSION}")) {
        problems.push(format!(
            "docs/layouts.md does not say `protocol version {PROTOCOL_VERSION}`"
        ));
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn a_layout_changes_only_with_a_protocol_version_bump() {
    let mut problems = Vec::new();
    for (name, table) in tables() {
        let got = fingerprint(&table);
        let pinned = FINGERPRINTS
            .iter()
            .find(|(v, n, _)| *v == PROTOCOL_VERSION && *n == name);
        match pinned {
            Some(&(_, _, want)) if got == want => {}
            Some(&(_, _, want)) => problems.push(format!(
                "the layout of {name} changed (fingerprint {got:#018x}, pinned {want:#018x} for \
                 protocol version {PROTOCOL_VERSION}): bump PROTOCOL_VERSION and pin \
                 ({}, \"{name}\", {got:#018x}) in FINGERPRINTS",
                PROTOCOL_VERSION + 1
            )),
            None => problems.push(format!(
                "no fingerprint pinned for {name} at protocol version {PROTOCOL_VERSION}: add \
                 ({PROTOCOL_VERSION}, \"{name}\", {got:#018x}) to FINGERPRINTS"
            )),
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
