//! Per-tick ground truth from a recording as CSV or JSON lines.
//!
//! One row (CSV) or one object (JSONL) per frame, in tick order. Numbers are written so that they
//! read back bit for bit: CSV uses Rust's `Display` for `f64` (the shortest decimal that
//! round-trips; `NaN`, `inf` and `-inf` for non-finite values, which `str::parse::<f64>` reads
//! back), JSONL uses `serde_json` (also shortest round-trip; non-finite values become `null`,
//! since JSON has no such numbers).
//!
//! Codes are written as names: phase `sweep` / `pursuit` / `capture`, roles `none` /
//! `follower` / `guard` / `encloser`, outcome `running` / `captured` / `escaped` / `timeout`
//! (the outcome after the tick). A code no variant has is written `unknown(<n>)`.
//!
//! Nothing here buffers: hand [`export`] a `BufWriter` when writing to a file.

use std::borrow::Cow;

use pegsim_interfaces::{AgentId, Outcome, Phase, Role, N_ROBOTS};
use pegsim_world::recording::Recording;
use pegsim_world::Frame;
use serde::ser::{Serialize, SerializeMap, Serializer};

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// CSV with a header row.
    Csv,
    /// One JSON object per tick.
    Jsonl,
}

/// Per-robot CSV columns and JSONL keys, in order.
const ROBOT_FIELDS: [&str; 5] = ["x", "y", "heading", "vl", "vr"];

/// Write `recording` in `format`.
///
/// Each row or object goes out in one `write_all`; the only errors are the writer's.
pub fn export(
    recording: &Recording,
    format: ExportFormat,
    out: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    match format {
        ExportFormat::Csv => write_csv(&recording.frames, out),
        ExportFormat::Jsonl => write_jsonl(&recording.frames, out),
    }
}

/// The CSV header row (without the line end): `t`, five columns per robot, `phase`, the three
/// roles, `outcome`.
pub fn csv_header() -> String {
    let mut columns = vec!["t".to_owned()];
    for agent in AgentId::ALL {
        let name = agent.name();
        columns.extend(ROBOT_FIELDS.iter().map(|field| format!("{name}_{field}")));
    }
    columns.push("phase".to_owned());
    columns.extend((1..=pegsim_interfaces::N_PURSUERS).map(|n| format!("role_p{n}")));
    columns.push("outcome".to_owned());
    columns.join(",")
}

/// Name of a phase code, or `unknown(<n>)`.
pub fn phase_name(code: u8) -> Cow<'static, str> {
    Phase::from_code(code).map_or_else(|| unknown(code), |p| Cow::Borrowed(p.as_str()))
}

/// Name of a role code, or `unknown(<n>)`.
pub fn role_name(code: u8) -> Cow<'static, str> {
    Role::from_code(code).map_or_else(|| unknown(code), |r| Cow::Borrowed(r.as_str()))
}

/// Name of an outcome code, or `unknown(<n>)`.
pub fn outcome_name(code: u8) -> Cow<'static, str> {
    Outcome::from_code(code).map_or_else(|| unknown(code), |o| Cow::Borrowed(o.as_str()))
}

fn unknown(code: u8) -> Cow<'static, str> {
    Cow::Owned(format!("unknown({code})"))
}

/// The five numbers of robot `index` in `frame`: x, y, heading, left and right wheel speed.
fn robot_values(frame: &Frame, index: usize) -> [f64; 5] {
    let [x, y, heading] = frame.poses[index];
    let [vl, vr] = frame.wheels[index];
    [x, y, heading, vl, vr]
}

fn write_csv(frames: &[Frame], out: &mut dyn std::io::Write) -> std::io::Result<()> {
    use std::fmt::Write as _;

    let mut line = csv_header();
    line.push('\n');
    out.write_all(line.as_bytes())?;
    for frame in frames {
        line.clear();
        // Writing to a String cannot fail.
        let _ = write!(line, "{}", frame.time);
        for index in 0..N_ROBOTS {
            for value in robot_values(frame, index) {
                let _ = write!(line, ",{value}");
            }
        }
        let _ = write!(line, ",{}", phase_name(frame.phase));
        for &role in &frame.roles {
            let _ = write!(line, ",{}", role_name(role));
        }
        let _ = writeln!(line, ",{}", outcome_name(frame.outcome));
        out.write_all(line.as_bytes())?;
    }
    Ok(())
}

fn write_jsonl(frames: &[Frame], out: &mut dyn std::io::Write) -> std::io::Result<()> {
    let mut line = Vec::new();
    for frame in frames {
        line.clear();
        serde_json::to_writer(&mut line, &JsonFrame(frame))?;
        line.push(b'\n');
        out.write_all(&line)?;
    }
    Ok(())
}

/// One frame as a JSON object: `t`, `tick`, one object per robot under its name, `phase`,
/// `roles`, `outcome` (in that key order).
struct JsonFrame<'a>(&'a Frame);

/// One robot's state: `{x, y, heading, vl, vr}`.
struct JsonRobot([f64; 5]);

impl Serialize for JsonRobot {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(ROBOT_FIELDS.len()))?;
        for (key, value) in ROBOT_FIELDS.iter().zip(self.0) {
            map.serialize_entry(key, &value)?;
        }
        map.end()
    }
}

impl Serialize for JsonFrame<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let frame = self.0;
        let mut map = serializer.serialize_map(Some(N_ROBOTS + 5))?;
        map.serialize_entry("t", &frame.time)?;
        map.serialize_entry("tick", &frame.tick)?;
        for agent in AgentId::ALL {
            map.serialize_entry(
                &agent.name(),
                &JsonRobot(robot_values(frame, agent.index())),
            )?;
        }
        map.serialize_entry("phase", &phase_name(frame.phase))?;
        let roles: Vec<Cow<'static, str>> = frame.roles.iter().map(|&r| role_name(r)).collect();
        map.serialize_entry("roles", &roles)?;
        map.serialize_entry("outcome", &outcome_name(frame.outcome))?;
        map.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_codes_are_named_not_panicked_on() {
        assert_eq!(phase_name(1), "pursuit");
        assert_eq!(phase_name(9), "unknown(9)");
        assert_eq!(role_name(3), "encloser");
        assert_eq!(role_name(200), "unknown(200)");
        assert_eq!(outcome_name(2), "escaped");
        assert_eq!(outcome_name(4), "unknown(4)");
    }

    #[test]
    fn header_has_the_documented_columns() {
        let header = csv_header();
        assert!(header.starts_with("t,evader_x,evader_y,evader_heading,evader_vl,evader_vr,p1_x,"));
        assert!(header.ends_with(",p3_vr,phase,role_p1,role_p2,role_p3,outcome"));
        assert_eq!(header.split(',').count(), 1 + 5 * N_ROBOTS + 1 + 3 + 1);
    }
}
