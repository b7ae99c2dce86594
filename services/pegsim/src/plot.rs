//! SVG trajectory plots (placeholder until written).

use pegsim_world::recording::Recording;

/// Draw the room, gate and paths.
pub fn trajectories_svg(_recording: &Recording) -> Result<String, String> {
    Err("plot is not written yet".into())
}
