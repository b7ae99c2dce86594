//! SVG trajectory plots, modelled on the paper's trajectory figures.
//!
//! The plot shows the room outline (with a faint 1 m grid inside), the gate as a thick amber
//! segment labelled `gate`, each robot's path in its own colour with the team phase shown by line
//! style (sweep thin and dashed, pursuit solid, capture thick), a hollow circle of the robot's
//! true size at each start (labelled E, P1, P2, P3) and a filled square at each end, a dotted
//! circle of the sensing range D around the evader at the first tick of the pursuit phase, a 1 m
//! scale bar, a legend, and a title with the outcome and the game time.
//!
//! World y points up; SVG y points down, so y is flipped. The room is scaled to fit an 800 px
//! wide (and at most 700 px high) box. Paths are thinned before drawing — points closer than
//! 1 cm to the last kept one are dropped, then points within a third of a pixel of the line
//! through their neighbours (Ramer–Douglas–Peucker) — but the first and last point of every
//! phase segment are always kept, so a full game stays well under half a megabyte.
//!
//! The last pose drawn is the last recorded one (tick `end − 1`): a frame holds the state at its
//! tick, and the pose the game ended at is not recorded. It is at most one step (a few mm) away.

// Drawing only: nothing here feeds a game, so std math is fine (see clippy.toml).
#![allow(clippy::disallowed_methods)]

use pegsim_geometry::LoadScenario;
use std::fmt::Write as _;

mod thin;
use thin::{simplify, thin_by_distance};

use pegsim_interfaces::scenario::{Scenario, ScenarioError};
use pegsim_interfaces::{AgentId, Outcome, Phase, N_ROBOTS};
use pegsim_world::recording::Recording;
use pegsim_world::Frame;

/// Why a recording could not be plotted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// The recording holds no frames, so there is nothing to draw.
    #[error("the recording holds no frames: there is no trajectory to plot")]
    NoFrames,
    /// The scenario in the recording's header does not parse or validate.
    #[error("the recording's header holds an invalid scenario: {0}")]
    InvalidScenario(#[source] ScenarioError),
}

/// Largest width of the room on the page, pixels.
const ROOM_MAX_WIDTH_PX: f64 = 800.0;
/// Largest height of the room on the page, pixels.
const ROOM_MAX_HEIGHT_PX: f64 = 700.0;
/// Space left and right of the room (and for labels outside it), pixels.
const MARGIN_PX: f64 = 40.0;
/// Smallest page width (room, or legend and title), pixels.
const MIN_WIDTH_PX: f64 = 800.0;
/// Height of the title band, pixels.
const TITLE_PX: f64 = 44.0;
/// Height of one legend row, pixels.
const LEGEND_ROW_PX: f64 = 24.0;
/// Width of one legend column, pixels.
const LEGEND_COLUMN_PX: f64 = 150.0;
/// Points closer than this to the last kept point are dropped (metres).
const MIN_STEP_M: f64 = 0.01;
/// Ramer–Douglas–Peucker tolerance, pixels.
const SIMPLIFY_TOLERANCE_PX: f64 = 1.0 / 3.0;

/// Robot colours by robot index: evader red, P1 blue, P2 green, P3 purple.
const ROBOT_COLOURS: [&str; N_ROBOTS] = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd"];
/// Labels at the starts, by robot index.
const ROBOT_LABELS: [&str; N_ROBOTS] = ["E", "P1", "P2", "P3"];
/// Colour of the gate.
const GATE_COLOUR: &str = "#f0a000";
/// Colour of the room outline.
const WALL_COLOUR: &str = "#222222";

/// How a phase is drawn.
struct LineStyle {
    /// Name used in the class attribute and the legend.
    name: &'static str,
    width: f64,
    dash: Option<&'static str>,
    opacity: f64,
}

const SWEEP_STYLE: LineStyle = LineStyle {
    name: "sweep",
    width: 1.4,
    dash: Some("6 4"),
    opacity: 0.6,
};
const PURSUIT_STYLE: LineStyle = LineStyle {
    name: "pursuit",
    width: 2.0,
    dash: None,
    opacity: 1.0,
};
const CAPTURE_STYLE: LineStyle = LineStyle {
    name: "capture",
    width: 4.0,
    dash: None,
    opacity: 1.0,
};
const UNKNOWN_STYLE: LineStyle = LineStyle {
    name: "unknown",
    width: 1.4,
    dash: Some("1 3"),
    opacity: 1.0,
};

fn line_style(phase: u8) -> &'static LineStyle {
    match Phase::from_code(phase) {
        Some(Phase::Sweep) => &SWEEP_STYLE,
        Some(Phase::Pursuit) => &PURSUIT_STYLE,
        Some(Phase::Capture) => &CAPTURE_STYLE,
        None => &UNKNOWN_STYLE,
    }
}

impl LineStyle {
    /// Stroke attributes (everything but the colour).
    fn attributes(&self) -> String {
        let mut text = format!("stroke-width=\"{}\"", self.width);
        if let Some(dash) = self.dash {
            let _ = write!(text, " stroke-dasharray=\"{dash}\"");
        }
        if self.opacity < 1.0 {
            let _ = write!(text, " stroke-opacity=\"{}\"", self.opacity);
        }
        text
    }
}

/// Metres to page pixels, y flipped.
#[derive(Debug, Clone, Copy)]
struct Transform {
    scale: f64,
    min_x: f64,
    max_y: f64,
    left: f64,
    top: f64,
}

impl Transform {
    fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.left + (p[0] - self.min_x) * self.scale,
            self.top + (self.max_y - p[1]) * self.scale,
        ]
    }
}

/// Appends formatted text to the document; writing to a `String` cannot fail.
struct Svg(String);

impl Svg {
    fn put(&mut self, args: std::fmt::Arguments<'_>) {
        let _ = self.0.write_fmt(args);
        self.0.push('\n');
    }
}

/// Escape text for XML content and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if c.is_control() => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// Points of a polyline attribute, one decimal.
fn points_attr(points: &[[f64; 2]]) -> String {
    let mut text = String::with_capacity(points.len() * 12);
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            text.push(' ');
        }
        let _ = write!(text, "{:.1},{:.1}", p[0], p[1]);
    }
    text
}

fn finite(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

fn position(frame: &Frame, robot: usize) -> [f64; 2] {
    [frame.poses[robot][0], frame.poses[robot][1]]
}

/// Runs of frames with the same phase code: `(first index, last index, phase)`.
fn phase_runs(frames: &[Frame]) -> Vec<(usize, usize, u8)> {
    let mut runs: Vec<(usize, usize, u8)> = Vec::new();
    for (i, frame) in frames.iter().enumerate() {
        match runs.last_mut() {
            Some(run) if run.2 == frame.phase => run.1 = i,
            _ => runs.push((i, i, frame.phase)),
        }
    }
    runs
}

/// Bounding box `[min_x, min_y, max_x, max_y]` of the room and every finite recorded position.
fn bounds(scenario: &Scenario, frames: &[Frame]) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let positions = frames
        .iter()
        .flat_map(|f| (0..N_ROBOTS).map(move |r| position(f, r)))
        .chain(scenario.vertices.iter().copied())
        .filter(|&p| finite(p));
    for p in positions {
        b = [
            b[0].min(p[0]),
            b[1].min(p[1]),
            b[2].max(p[0]),
            b[3].max(p[1]),
        ];
    }
    // A validated room has finite vertices and positive extent; guard against a degenerate box
    // anyway, so that the scale stays finite.
    if !b.iter().all(|v| v.is_finite()) {
        return [0.0, 0.0, 1.0, 1.0];
    }
    if b[2] - b[0] <= 1e-9 {
        b[2] = b[0] + 1.0;
    }
    if b[3] - b[1] <= 1e-9 {
        b[3] = b[1] + 1.0;
    }
    b
}

/// Draw the room, gate and paths of `recording` as a standalone SVG document.
///
/// Errors: [`PlotError::NoFrames`] for a recording without frames, and
/// [`PlotError::InvalidScenario`] when the header's scenario does not validate.
pub fn trajectories_svg(recording: &Recording) -> Result<String, PlotError> {
    let frames = &recording.frames;
    let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
        return Err(PlotError::NoFrames);
    };
    let scenario =
        Scenario::from_toml(&recording.header.scenario_toml).map_err(PlotError::InvalidScenario)?;

    let [min_x, min_y, max_x, max_y] = bounds(&scenario, frames);
    let scale = (ROOM_MAX_WIDTH_PX / (max_x - min_x)).min(ROOM_MAX_HEIGHT_PX / (max_y - min_y));
    let room_w = (max_x - min_x) * scale;
    let room_h = (max_y - min_y) * scale;
    // The legend needs about 700 px; a narrow room is centred on a wider page.
    let width = (room_w + 2.0 * MARGIN_PX).max(MIN_WIDTH_PX);
    let tf = Transform {
        scale,
        min_x,
        max_y,
        left: (width - room_w) / 2.0,
        top: TITLE_PX + MARGIN_PX,
    };
    let below = tf.top + room_h + MARGIN_PX;
    let legend_top = below + 2.0 * LEGEND_ROW_PX;
    let height = legend_top + 3.0 * LEGEND_ROW_PX + 12.0;

    let mut svg = Svg(String::with_capacity(64 * 1024));
    svg.put(format_args!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" \
         viewBox=\"0 0 {width:.0} {height:.0}\" font-family=\"Helvetica, Arial, sans-serif\" font-size=\"13\">"
    ));
    svg.put(format_args!(
        "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>"
    ));

    title(&mut svg, recording, &scenario, first, last, width);
    room(&mut svg, &scenario, &tf);
    detection_circle(&mut svg, frames, &scenario, &tf);
    paths(&mut svg, frames, &tf);
    marks(&mut svg, first, last, &scenario, &tf);
    scale_bar(&mut svg, &tf, below);
    legend(&mut svg, legend_top);

    svg.put(format_args!("</svg>"));
    Ok(svg.0)
}

fn title(
    svg: &mut Svg,
    recording: &Recording,
    scenario: &Scenario,
    first: &Frame,
    last: &Frame,
    width: f64,
) {
    let dt = scenario.params.dt;
    let outcome = Outcome::from_code(last.outcome);
    // The outcome is the state after the last tick, so a finished game ended one step later.
    let (verdict, time) = match outcome {
        Some(Outcome::Running) => (
            "still running when the recording ends".to_owned(),
            last.time,
        ),
        Some(o) => (o.as_str().to_owned(), last.time + dt),
        None => (format!("outcome unknown({})", last.outcome), last.time + dt),
    };
    let mut text = format!(
        "{} \u{b7} seed {} \u{2014} {verdict} at t = {time:.2} s",
        scenario.name, recording.header.seed
    );
    if recording.torn.is_some() {
        text.push_str(" (torn recording)");
    }
    svg.put(format_args!(
        "<text id=\"title\" x=\"{:.1}\" y=\"28\" text-anchor=\"middle\" font-size=\"17\" font-weight=\"bold\">{}</text>",
        width / 2.0,
        escape(&text)
    ));
    let ticks = last.tick.saturating_sub(first.tick) + 1;
    svg.put(format_args!(
        "<text x=\"{:.1}\" y=\"46\" text-anchor=\"middle\" font-size=\"11\" fill=\"#555555\">{} frames, dt = {} s, D = {} m</text>",
        width / 2.0,
        ticks,
        dt,
        scenario.params.sensing_range
    ));
}

fn room(svg: &mut Svg, scenario: &Scenario, tf: &Transform) {
    let outline: Vec<[f64; 2]> = scenario.vertices.iter().map(|&v| tf.apply(v)).collect();
    let outline = points_attr(&outline);
    svg.put(format_args!(
        "<defs><clipPath id=\"room-clip\"><polygon points=\"{outline}\"/></clipPath></defs>"
    ));

    // A faint 1 m grid inside the room.
    let xs = scenario.vertices.iter().map(|v| v[0]);
    let ys = scenario.vertices.iter().map(|v| v[1]);
    let (x0, x1) = (
        xs.clone().fold(f64::INFINITY, f64::min),
        xs.fold(f64::NEG_INFINITY, f64::max),
    );
    let (y0, y1) = (
        ys.clone().fold(f64::INFINITY, f64::min),
        ys.fold(f64::NEG_INFINITY, f64::max),
    );
    let mut grid = String::new();
    let mut x = x0.ceil();
    while x <= x1 && grid.len() < 64 * 1024 {
        let (a, b) = (tf.apply([x, y0]), tf.apply([x, y1]));
        let _ = write!(grid, "M{:.1} {:.1}V{:.1}", a[0], a[1], b[1]);
        x += 1.0;
    }
    let mut y = y0.ceil();
    while y <= y1 && grid.len() < 64 * 1024 {
        let (a, b) = (tf.apply([x0, y]), tf.apply([x1, y]));
        let _ = write!(grid, "M{:.1} {:.1}H{:.1}", a[0], a[1], b[0]);
        y += 1.0;
    }
    if !grid.is_empty() {
        svg.put(format_args!(
            "<path id=\"grid\" d=\"{grid}\" stroke=\"#e4e4e4\" stroke-width=\"1\" fill=\"none\" clip-path=\"url(#room-clip)\"/>"
        ));
    }
    svg.put(format_args!(
        "<polygon id=\"room\" points=\"{outline}\" fill=\"none\" stroke=\"{WALL_COLOUR}\" stroke-width=\"2\" stroke-linejoin=\"round\"/>"
    ));

    // The gate, with its label just outside the room (vertices run counter-clockwise, so the
    // outward normal of an edge is its direction turned clockwise).
    let [o1, o2] = scenario.gate;
    let (a, b) = (tf.apply(o1), tf.apply(o2));
    let (dx, dy) = (o2[0] - o1[0], o2[1] - o1[1]);
    let len = dx.hypot(dy).max(1e-12);
    let outward = [dy / len, -dx / len];
    let mid = [(o1[0] + o2[0]) / 2.0, (o1[1] + o2[1]) / 2.0];
    let label = tf.apply(mid);
    // Outward in page pixels: y flips.
    let (lx, ly) = (
        label[0] + outward[0] * 18.0,
        label[1] - outward[1] * 18.0 + 4.0,
    );
    svg.put(format_args!(
        "<g id=\"gate\"><line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{GATE_COLOUR}\" stroke-width=\"7\" stroke-linecap=\"butt\"/>\
         <text x=\"{lx:.1}\" y=\"{ly:.1}\" text-anchor=\"middle\" font-weight=\"bold\" fill=\"#b07000\">gate</text></g>",
        a[0], a[1], b[0], b[1]
    ));
}

/// A dotted circle of radius D around the evader at the first tick out of the sweep phase.
fn detection_circle(svg: &mut Svg, frames: &[Frame], scenario: &Scenario, tf: &Transform) {
    let Some(frame) = frames.iter().find(|f| f.phase != Phase::Sweep.code()) else {
        return;
    };
    let evader = position(frame, AgentId::Evader.index());
    if !finite(evader) {
        return;
    }
    let c = tf.apply(evader);
    svg.put(format_args!(
        "<circle id=\"detection\" cx=\"{:.1}\" cy=\"{:.1}\" r=\"{:.1}\" fill=\"{}\" fill-opacity=\"0.05\" \
         stroke=\"#777777\" stroke-width=\"1\" stroke-dasharray=\"2 3\" clip-path=\"url(#room-clip)\"/>",
        c[0],
        c[1],
        scenario.params.sensing_range * tf.scale,
        ROBOT_COLOURS[0]
    ));
}

fn paths(svg: &mut Svg, frames: &[Frame], tf: &Transform) {
    let runs = phase_runs(frames);
    let min_step = MIN_STEP_M * tf.scale;
    for agent in AgentId::ALL {
        let robot = agent.index();
        svg.put(format_args!(
            "<g id=\"path-{}\" stroke=\"{}\" fill=\"none\" stroke-linejoin=\"round\" stroke-linecap=\"round\">",
            agent.name(),
            ROBOT_COLOURS[robot]
        ));
        for &(start, end, phase) in &runs {
            // Include the first point of the next run, so that the segments join up.
            let stop = (end + 1).min(frames.len() - 1);
            let points: Vec<[f64; 2]> = frames[start..=stop]
                .iter()
                .map(|f| position(f, robot))
                .filter(|&p| finite(p))
                .map(|p| tf.apply(p))
                .collect();
            if points.is_empty() {
                continue;
            }
            let points = simplify(&thin_by_distance(&points, min_step), SIMPLIFY_TOLERANCE_PX);
            let style = line_style(phase);
            svg.put(format_args!(
                "<polyline class=\"{}\" {} points=\"{}\"/>",
                style.name,
                style.attributes(),
                points_attr(&points)
            ));
        }
        svg.put(format_args!("</g>"));
    }
}

fn marks(svg: &mut Svg, first: &Frame, last: &Frame, scenario: &Scenario, tf: &Transform) {
    let radius_px = (scenario.params.radius * tf.scale).max(4.0);
    svg.put(format_args!("<g id=\"marks\">"));
    for agent in AgentId::ALL {
        let robot = agent.index();
        let colour = ROBOT_COLOURS[robot];
        let end = position(last, robot);
        if finite(end) {
            let e = tf.apply(end);
            svg.put(format_args!(
                "<rect class=\"end\" x=\"{:.1}\" y=\"{:.1}\" width=\"9\" height=\"9\" fill=\"{colour}\" stroke=\"white\" stroke-width=\"1\"/>",
                e[0] - 4.5,
                e[1] - 4.5
            ));
        }
        let start = position(first, robot);
        if finite(start) {
            let s = tf.apply(start);
            svg.put(format_args!(
                "<circle class=\"start\" cx=\"{:.1}\" cy=\"{:.1}\" r=\"{radius_px:.1}\" fill=\"white\" fill-opacity=\"0.6\" stroke=\"{colour}\" stroke-width=\"2\"/>",
                s[0], s[1]
            ));
            svg.put(format_args!(
                "<text class=\"label\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-weight=\"bold\" fill=\"{colour}\" \
                 stroke=\"white\" stroke-width=\"3\" paint-order=\"stroke\">{}</text>",
                s[0],
                s[1] - radius_px - 4.0,
                ROBOT_LABELS[robot]
            ));
        }
    }
    svg.put(format_args!("</g>"));
}

fn scale_bar(svg: &mut Svg, tf: &Transform, y: f64) {
    let x0 = tf.left;
    let x1 = x0 + tf.scale;
    svg.put(format_args!(
        "<g id=\"scale-bar\" stroke=\"black\" stroke-width=\"2\"><path d=\"M{x0:.1} {:.1}V{y:.1}H{x1:.1}V{:.1}\" fill=\"none\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" stroke=\"none\">1 m</text></g>",
        y - 5.0,
        y - 5.0,
        (x0 + x1) / 2.0,
        y + 15.0
    ));
}

fn legend(svg: &mut Svg, top: f64) {
    let x = MARGIN_PX;
    svg.put(format_args!("<g id=\"legend\">"));
    // Row 1: robots.
    let mut cx = x;
    let y = top;
    let names = ["evader (E)", "pursuer P1", "pursuer P2", "pursuer P3"];
    for (colour, name) in ROBOT_COLOURS.iter().zip(names) {
        svg.put(format_args!(
            "<line x1=\"{cx:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{colour}\" stroke-width=\"3\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\">{name}</text>",
            cx + 28.0,
            cx + 34.0,
            y + 4.5
        ));
        cx += LEGEND_COLUMN_PX;
    }
    // Row 2: phases.
    let y = top + LEGEND_ROW_PX;
    let mut cx = x;
    for style in [&SWEEP_STYLE, &PURSUIT_STYLE, &CAPTURE_STYLE] {
        svg.put(format_args!(
            "<line x1=\"{cx:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#444444\" {}/>\
             <text x=\"{:.1}\" y=\"{:.1}\">{} phase</text>",
            cx + 28.0,
            style.attributes(),
            cx + 34.0,
            y + 4.5,
            style.name
        ));
        cx += LEGEND_COLUMN_PX;
    }
    // Row 3: marks, gate, sensing circle.
    let y = top + 2.0 * LEGEND_ROW_PX;
    svg.put(format_args!(
        "<circle cx=\"{:.1}\" cy=\"{y:.1}\" r=\"6\" fill=\"white\" stroke=\"#444444\" stroke-width=\"2\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\">start</text>",
        x + 8.0,
        x + 20.0,
        y + 4.5
    ));
    svg.put(format_args!(
        "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"9\" height=\"9\" fill=\"#444444\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\">end</text>",
        x + LEGEND_COLUMN_PX + 3.5,
        y - 4.5,
        x + LEGEND_COLUMN_PX + 20.0,
        y + 4.5
    ));
    svg.put(format_args!(
        "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{GATE_COLOUR}\" stroke-width=\"7\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\">gate</text>",
        x + 2.0 * LEGEND_COLUMN_PX,
        x + 2.0 * LEGEND_COLUMN_PX + 28.0,
        x + 2.0 * LEGEND_COLUMN_PX + 34.0,
        y + 4.5
    ));
    svg.put(format_args!(
        "<circle cx=\"{:.1}\" cy=\"{y:.1}\" r=\"7\" fill=\"none\" stroke=\"#777777\" stroke-width=\"1\" stroke-dasharray=\"2 3\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\">sensing range D around E at detection</text>",
        x + 3.0 * LEGEND_COLUMN_PX + 8.0,
        x + 3.0 * LEGEND_COLUMN_PX + 22.0,
        y + 4.5
    ));
    svg.put(format_args!("</g>"));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_at_phase_changes() {
        let frame = |phase| Frame {
            tick: 0,
            time: 0.0,
            poses: [[0.0; 3]; N_ROBOTS],
            wheels: [[0.0; 2]; N_ROBOTS],
            phase,
            roles: [0; 3],
            commanded: [true; N_ROBOTS],
            memories: Vec::new(),
            outcome: 0,
        };
        let frames = [frame(0), frame(0), frame(1), frame(2), frame(2)];
        assert_eq!(phase_runs(&frames), vec![(0, 1, 0), (2, 2, 1), (3, 4, 2)]);
    }

    #[test]
    fn escape_handles_markup() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
