//! The shared-memory layouts other languages read (docs/layouts.md) are the compiler's.
//!
//! For each documented message the table of fields (name, type, offset, size, and the padding
//! between them) is computed here with `offset_of!` and compared with the table in
//! docs/layouts.md, so the page cannot drift from the code. And each table's fingerprint is
//! pinned per protocol version: changing a layout without bumping
//! `pegsim_interfaces::PROTOCOL_VERSION` fails here, with the new fingerprint to pin for the
//! new version.

use std::mem::{offset_of, size_of, size_of_val};

use pegsim_interfaces::{GroundTruth, Pose, PROTOCOL_VERSION};

/// (protocol version, message, fingerprint of its table). Add a line when the version is bumped.
const FINGERPRINTS: &[(u32, &str, u64)] = &[
    (3, "Pose", 0x3019_977e_746d_d373),
    (3, "GroundTruth", 0x7eab_c9fe_be38_6359),
];

/// A field's type as the docs write it: Rust syntax without module paths.
fn type_name_of<T>(_: &T) -> String {
    let full = std::any::type_name::<T>();
    full.replace("pegsim_interfaces::common::", "")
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

#[test]
fn documented_tables_are_the_compilers() {
    let docs = docs();
    for (name, table) in tables() {
        let start = format!("<!-- layout {name} -->\n");
        let Some(begin) = docs.find(&start) else {
            panic!(
                "docs/layouts.md has no `<!-- layout {name} -->` section; it should read:\n{table}"
            );
        };
        let body = &docs[begin + start.len()..];
        let end = body.find("<!-- /layout -->").unwrap_or(body.len());
        assert_eq!(
            &body[..end],
            table,
            "docs/layouts.md's table of {name} differs from the code; the code's is above"
        );
    }
    assert!(
        docs.contains(&format!("protocol version {PROTOCOL_VERSION}")),
        "docs/layouts.md does not say `protocol version {PROTOCOL_VERSION}`"
    );
}

#[test]
fn a_layout_changes_only_with_a_protocol_version_bump() {
    for (name, table) in tables() {
        let got = fingerprint(&table);
        let pinned = FINGERPRINTS
            .iter()
            .find(|(v, n, _)| *v == PROTOCOL_VERSION && *n == name);
        match pinned {
            Some(&(_, _, want)) => assert_eq!(
                got,
                want,
                "the layout of {name} changed (fingerprint {got:#018x}, pinned {want:#018x} for \
                 protocol version {PROTOCOL_VERSION}): bump PROTOCOL_VERSION and pin \
                 ({}, \"{name}\", {got:#018x}) in FINGERPRINTS",
                PROTOCOL_VERSION + 1
            ),
            None => panic!(
                "no fingerprint pinned for {name} at protocol version {PROTOCOL_VERSION}: add \
                 ({PROTOCOL_VERSION}, \"{name}\", {got:#018x}) to FINGERPRINTS"
            ),
        }
    }
}
