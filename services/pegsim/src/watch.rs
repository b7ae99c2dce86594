//! `pegsim watch`: a terminal monitor of a live run. It subscribes to the run's ground truth
//! (monitors may; agents never do) and redraws tick, time, phase, roles, distances and a small
//! map of the room a few times a second until the game ends.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{GroundTruth, Outcome, Phase, Role, N_ROBOTS};
use pegsim_transport::{open_node, subscriber, TransportError};

/// Map size in characters.
const MAP_W: usize = 64;
const MAP_H: usize = 22;

/// Why watching failed.
#[derive(Debug, thiserror::Error)]
pub enum WatchError {
    /// iceoryx2 failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// No run to watch, or several.
    #[error("{0}")]
    NoRun(String),
}

/// Run ids with a live ground-truth service.
pub fn live_runs() -> Vec<String> {
    pegsim_transport::service_names()
        .iter()
        .filter_map(|name| {
            name.strip_prefix("pegsim/")?
                .strip_suffix("/truth")
                .map(str::to_string)
        })
        .collect()
}

/// Draw one frame of the monitor.
pub fn render(t: &GroundTruth) -> String {
    let n = (t.room_vertices as usize).min(t.room.len());
    let room = &t.room[..n];
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in room.iter().chain(
        t.poses
            .iter()
            .map(|p| [p.x, p.y])
            .collect::<Vec<_>>()
            .iter(),
    ) {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let span = [(hi[0] - lo[0]).max(1e-6), (hi[1] - lo[1]).max(1e-6)];
    let cell = |p: [f64; 2]| {
        let c = ((p[0] - lo[0]) / span[0] * (MAP_W - 1) as f64)
            .round()
            .clamp(0.0, (MAP_W - 1) as f64) as usize;
        let r = ((hi[1] - p[1]) / span[1] * (MAP_H - 1) as f64)
            .round()
            .clamp(0.0, (MAP_H - 1) as f64) as usize;
        (r, c)
    };
    let mut grid = vec![vec![' '; MAP_W]; MAP_H];
    // Room outline and gate, sampled along the edges.
    let stroke = |a: [f64; 2], b: [f64; 2], ch: char, grid: &mut Vec<Vec<char>>| {
        for s in 0..=200 {
            let f = s as f64 / 200.0;
            let (r, c) = cell([a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f]);
            grid[r][c] = ch;
        }
    };
    for i in 0..n {
        stroke(room[i], room[(i + 1) % n], '.', &mut grid);
    }
    stroke(t.gate[0], t.gate[1], '=', &mut grid);
    for (i, p) in t.poses.iter().enumerate() {
        let (r, c) = cell([p.x, p.y]);
        grid[r][c] = if i == 0 {
            'E'
        } else {
            char::from(b'0' + i as u8)
        };
    }
    let phase = Phase::from_code(t.phase).map_or("?", Phase::as_str);
    let outcome = Outcome::from_code(t.outcome).map_or("?", Outcome::as_str);
    let roles: Vec<&str> = t
        .roles
        .iter()
        .map(|&r| Role::from_code(r).map_or("?", Role::as_str))
        .collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "tick {:>6}  t = {:>7.2} s  phase {:<8} {}",
        t.tick, t.time, phase, outcome
    );
    let _ = writeln!(
        out,
        "roles: P1 {}  P2 {}  P3 {}",
        roles[0], roles[1], roles[2]
    );
    let _ = write!(out, "distance since detection (m):");
    for (i, d) in t.distances.iter().enumerate().take(N_ROBOTS) {
        let _ = write!(
            out,
            " {} {:.2}",
            if i == 0 {
                "E".to_string()
            } else {
                format!("P{i}")
            },
            d
        );
    }
    out.push('\n');
    for row in grid {
        out.extend(row);
        out.push('\n');
    }
    out
}

/// Watch run `run_id` (or the only live run) until its game ends or nothing comes for `quiet`.
pub fn watch(
    run_id: Option<String>,
    quiet: Duration,
    out: &mut dyn std::io::Write,
) -> Result<GroundTruth, WatchError> {
    let run_id = match run_id {
        Some(r) => r,
        None => {
            let runs = live_runs();
            match runs.as_slice() {
                [only] => only.clone(),
                [] => {
                    return Err(WatchError::NoRun(
                        "no live pegsim run found (start one with `pegsim run --realtime`)".into(),
                    ))
                }
                many => {
                    return Err(WatchError::NoRun(format!(
                        "several live runs, pick one with --run-id: {}",
                        many.join(", ")
                    )))
                }
            }
        }
    };
    let node = open_node(&run_id, &format!("watch{}", std::process::id()))?;
    let truth = subscriber::<GroundTruth>(&node, &names::truth(&run_id))?;
    let mut last: Option<GroundTruth> = None;
    let mut heard = Instant::now();
    let mut drawn = Instant::now() - Duration::from_secs(1);
    loop {
        truth.drain(|t| {
            last = Some(t);
            heard = Instant::now();
        })?;
        if let Some(t) = &last {
            let over = t.outcome != Outcome::Running.code();
            if over || drawn.elapsed() >= Duration::from_millis(100) {
                let _ = write!(out, "\x1b[H\x1b[2J{}", render(t));
                let _ = out.flush();
                drawn = Instant::now();
            }
            if over {
                return Ok(*t);
            }
        }
        if heard.elapsed() > quiet {
            return Err(WatchError::NoRun(format!(
                "nothing from run {run_id} for {quiet:?}; it has ended or not begun"
            )));
        }
        // The display's refresh cycle; iceoryx2's node wait also ends on SIGINT/SIGTERM.
        if node.wait(Duration::from_millis(20)).is_err() {
            return last.ok_or_else(|| WatchError::NoRun("interrupted".into()));
        }
    }
}
