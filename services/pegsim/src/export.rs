//! Per-tick ground truth from a recording as CSV or JSON lines (placeholder until written).

use pegsim_world::recording::Recording;

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// CSV with a header row.
    Csv,
    /// One JSON object per tick.
    Jsonl,
}

/// Write `recording` in `format`.
pub fn export(_recording: &Recording, _format: ExportFormat, _out: &mut dyn std::io::Write) -> std::io::Result<()> {
    Err(std::io::Error::other("export is not written yet"))
}
