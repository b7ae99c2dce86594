//! `pegsim study map`: capture probability over the evader's start position.
//!
//! A grid of cells over the paper room's bounding box; in each cell, K fixed headings
//! (π/K + 2πk/K) and `runs` seeds per heading, the evader starting at the cell's centre. Cells
//! whose centre is closer than r to a wall (or outside the room) or within D of a pursuer's
//! start are skipped (the world refuses such starts). Game `((iy·nx + ix)·K + k)·runs + j`
//! plays seed `batch::game_seed(seed, that index)`; both sweeps play the same seeds.

use pegsim_geometry::scenario::min_wall_distance;
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{FixedStart, Scenario, StartSpec, SweepKind};
use pegsim_world::GameSummary;

use super::svg::{self, Anchor, Svg};
use super::{
    counter, fmt_opt, md_table, provenance, run_games, with_sweep, Col, Common, Figures, Job,
    Report,
};
use crate::batch::game_seed;

/// The map's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapConfig {
    /// Columns × rows of cells over the room's bounding box.
    pub cells: (u32, u32),
    /// Headings per cell.
    pub headings: u32,
    /// Seeds per (cell, heading).
    pub runs: u64,
}

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig {
            cells: (13, 11),
            headings: 4,
            runs: 1,
        }
    }
}

/// One cell of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Column, from the left.
    pub ix: u32,
    /// Row, from the bottom.
    pub iy: u32,
    /// Centre (m).
    pub centre: [f64; 2],
    /// Size `[w, h]` (m).
    pub size: [f64; 2],
    /// Why the cell is not played, if it is not.
    pub skipped: Option<String>,
}

/// The grid over `scenario`'s room.
pub fn grid(scenario: &Scenario, cells: (u32, u32)) -> Vec<Cell> {
    let (lo, hi) = bounds(&scenario.vertices);
    let (nx, ny) = (cells.0.max(1), cells.1.max(1));
    let size = [(hi[0] - lo[0]) / nx as f64, (hi[1] - lo[1]) / ny as f64];
    let r = scenario.params.radius;
    let d = scenario.params.sensing_range;
    let starts = scenario.pursuer_starts();
    let mut out = Vec::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let centre = [
                lo[0] + (ix as f64 + 0.5) * size[0],
                lo[1] + (iy as f64 + 0.5) * size[1],
            ];
            let clearance = min_wall_distance(&scenario.vertices, centre);
            let near = starts
                .iter()
                .map(|s| pegsim_math::hypot(s[0] - centre[0], s[1] - centre[1]))
                .fold(f64::INFINITY, f64::min);
            let skipped = if clearance < r {
                Some(format!(
                    "centre {clearance:.2} m from a wall (outside, or closer than r)"
                ))
            } else if near < d {
                Some(format!("centre {near:.2} m from a pursuer's start (< D)"))
            } else {
                None
            };
            out.push(Cell {
                ix,
                iy,
                centre,
                size,
                skipped,
            });
        }
    }
    out
}

fn bounds(vertices: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for v in vertices {
        for k in 0..2 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    (lo, hi)
}

/// Heading k of K.
pub fn heading(k: u32, count: u32) -> f64 {
    let c = count.max(1) as f64;
    std::f64::consts::PI / c + std::f64::consts::TAU * k as f64 / c
}

/// `scenario` with the evader's start fixed.
pub fn fixed_start(scenario: &Scenario, x: f64, y: f64, heading: f64) -> anyhow::Result<Scenario> {
    let mut file = scenario.source.clone();
    file.evader.start = StartSpec::Fixed(FixedStart { x, y, heading });
    Ok(Scenario::from_file(file)?)
}

/// Results of one (cell, sweep).
struct CellResult {
    cell: usize,
    sweep: SweepKind,
    games: Vec<GameSummary>,
    figures: Figures,
}

/// Run the map.
pub fn study(cfg: &MapConfig, common: &Common) -> anyhow::Result<Report> {
    let base = Scenario::paper();
    let cells = grid(&base, cfg.cells);
    let (nx, ny) = (cfg.cells.0.max(1), cfg.cells.1.max(1));
    let k_count = cfg.headings.max(1);
    let runs = cfg.runs.max(1);
    let mut scenarios = Vec::new();
    let mut jobs = Vec::new();
    // (cell index, sweep) of each job, to group the results.
    let mut owner = Vec::new();
    for (ci, cell) in cells.iter().enumerate() {
        if cell.skipped.is_some() {
            continue;
        }
        for k in 0..k_count {
            let s = fixed_start(&base, cell.centre[0], cell.centre[1], heading(k, k_count))?;
            for &sweep in &common.sweeps {
                scenarios.push(with_sweep(&s, sweep));
                let si = scenarios.len() - 1;
                for j in 0..runs {
                    let linear = (cell.iy * nx + cell.ix) as u64;
                    let index = (linear * k_count as u64 + k as u64) * runs + j;
                    jobs.push(Job {
                        scenario: si,
                        seed: game_seed(common.seed, index),
                    });
                    owner.push((ci, sweep));
                }
            }
        }
    }
    let progress = common.progress("map");
    let games = run_games(&scenarios, &jobs, common.jobs, &progress)?;

    let mut results: Vec<CellResult> = Vec::new();
    let mut counterexamples = Vec::new();
    for (ci, cell) in cells.iter().enumerate() {
        if cell.skipped.is_some() {
            continue;
        }
        for &sweep in &common.sweeps {
            let mine: Vec<GameSummary> = owner
                .iter()
                .zip(&games)
                .filter(|((c, s), _)| *c == ci && *s == sweep)
                .map(|(_, g)| g.clone())
                .collect();
            counterexamples.extend(counter::collect(
                "map",
                &format!("cell-{}-{}", cell.ix, cell.iy),
                &base,
                &mine,
            )?);
            results.push(CellResult {
                cell: ci,
                sweep,
                figures: Figures::of(&mine),
                games: mine,
            });
        }
    }

    // Tables.
    let mut md = format!(
        "## Capture probability over the evader's start (paper room)\n\n\
         {nx} × {ny} cells of {:.2} m × {:.2} m; {k_count} heading(s) per cell (π/K + 2πk/K), {runs} seed(s) per heading; \
         the evader starts at the cell centre. Skipped: cells whose centre is closer than r to a wall \
         or within D of a pursuer's start. Played cells: {} of {}; games: {}.\n\n",
        cells.first().map_or(0.0, |c| c.size[0]),
        cells.first().map_or(0.0, |c| c.size[1]),
        cells.iter().filter(|c| c.skipped.is_none()).count(),
        cells.len(),
        games.len()
    );
    let mut summary_rows = Vec::new();
    for &sweep in &common.sweeps {
        let all: Vec<&GameSummary> = results
            .iter()
            .filter(|r| r.sweep == sweep)
            .flat_map(|r| &r.games)
            .collect();
        let f = Figures::of(all.iter().copied());
        let worst = results
            .iter()
            .filter(|r| r.sweep == sweep)
            .filter_map(|r| r.figures.capture_rate.map(|x| (x, r.cell)))
            .fold(None::<(f64, usize)>, |acc, x| match acc {
                Some(a) if a.0 <= x.0 => Some(a),
                _ => Some(x),
            });
        let below = results
            .iter()
            .filter(|r| r.sweep == sweep && r.figures.capture_rate.is_some_and(|x| x < 1.0))
            .count();
        summary_rows.push(vec![
            sweep.as_str().to_string(),
            f.runs.to_string(),
            format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
            f.escaped_unseen.to_string(),
            f.rate_cell(),
            super::median_cell(&f.interception_time_s),
            below.to_string(),
            worst.map_or("–".into(), |(x, c)| {
                format!(
                    "{:.0} % at ({:.2}, {:.2})",
                    100.0 * x,
                    cells[c].centre[0],
                    cells[c].centre[1]
                )
            }),
        ]);
    }
    md += &md_table(
        &[
            "sweep",
            "games",
            "captured / escaped / timeout",
            "escaped unseen",
            "capture rate [95 % CI]",
            "interception time (s), median (p10–p90)",
            "cells below 100 %",
            "lowest cell",
        ],
        &summary_rows,
    );
    for &sweep in &common.sweeps {
        for (title, value) in [
            ("capture probability (%)", 0usize),
            ("median interception time (s)", 1usize),
        ] {
            md += &format!(
                "\n**{} sweep: {title} by cell** (rows from the far wall y = {:.1} m down to the gate wall; `·` = skipped)\n\n",
                sweep.as_str(),
                base.vertices.iter().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max)
            );
            let mut header: Vec<String> = vec!["y \\ x".into()];
            for ix in 0..nx {
                header.push(format!("{:.2}", cells[ix as usize].centre[0]));
            }
            let mut rows = Vec::new();
            for iy in (0..ny).rev() {
                let mut row = vec![format!("{:.2}", cells[(iy * nx) as usize].centre[1])];
                for ix in 0..nx {
                    let ci = (iy * nx + ix) as usize;
                    let cell = results.iter().find(|r| r.cell == ci && r.sweep == sweep);
                    row.push(match cell {
                        None => "·".into(),
                        Some(r) if value == 0 => {
                            fmt_opt(r.figures.capture_rate.map(|x| 100.0 * x), 0)
                        }
                        Some(r) => fmt_opt(r.figures.interception_time_s.median, 1),
                    });
                }
                rows.push(row);
            }
            let h: Vec<&str> = header.iter().map(|s| s.as_str()).collect();
            md += &md_table(&h, &rows);
        }
    }
    md += "\nFigure: `map.svg` (top: capture probability per cell, bottom: median interception time; the gate in amber, the pursuers' starts as black dots, skipped cells grey).\n\n";
    let all_games: Vec<&GameSummary> = results.iter().flat_map(|r| &r.games).collect();
    md += &counter::section(
        &counterexamples,
        &Figures::of(all_games.iter().copied()),
        "map",
    );
    md += "\n";
    md += &provenance(
        &format!(
            "pegsim study map --cells {nx}x{ny} --headings {k_count} --runs {runs} --seed {} --sweep {}",
            common.seed,
            sweep_flag(&common.sweeps)
        ),
        common,
    );

    // CSV.
    let map_columns = Col::with_outcomes(&[
        Col::InterceptionMedian,
        Col::GameTimeMedian,
        Col::Held,
        Col::HeldEscaped,
    ]);
    let mut csv_rows = Vec::new();
    for (ci, cell) in cells.iter().enumerate() {
        match &cell.skipped {
            Some(why) => csv_rows.push(vec![
                cell.ix.to_string(),
                cell.iy.to_string(),
                format!("{}", cell.centre[0]),
                format!("{}", cell.centre[1]),
                String::new(),
                format!("skipped: {why}"),
                "0".into(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
            ]),
            None => {
                for r in results.iter().filter(|r| r.cell == ci) {
                    let f = &r.figures;
                    let mut row = vec![
                        cell.ix.to_string(),
                        cell.iy.to_string(),
                        format!("{}", cell.centre[0]),
                        format!("{}", cell.centre[1]),
                        r.sweep.as_str().to_string(),
                        "played".into(),
                    ];
                    row.extend(f.cells(&map_columns));
                    csv_rows.push(row);
                }
            }
        }
    }
    let csv = super::csv(
        &["ix", "iy", "x", "y", "sweep", "status"]
            .into_iter()
            .chain(Col::names(&map_columns))
            .collect::<Vec<_>>(),
        &csv_rows,
    );

    let svg_text = heatmap_svg(&base, &cells, &results_view(&results), &common.sweeps);
    let mut files = vec![
        ("map.md".to_string(), md.clone()),
        ("map.csv".to_string(), csv),
        ("map.svg".to_string(), svg_text),
    ];
    for c in &counterexamples {
        files.push((c.path(), c.toml.clone()));
    }
    let json = serde_json::json!({
        "study": "map",
        "cells": [nx, ny],
        "headings": k_count,
        "runs": runs,
        "seed": common.seed,
        "games": games.len(),
        "by_sweep": common.sweeps.iter().map(|s| {
            let all: Vec<&GameSummary> = results.iter().filter(|r| r.sweep == *s).flat_map(|r| &r.games).collect();
            (s.as_str().to_string(), serde_json::to_value(Figures::of(all.iter().copied())).unwrap_or_default())
        }).collect::<serde_json::Map<_, _>>(),
        "counterexamples": counterexamples.iter().map(|c| c.path()).collect::<Vec<_>>(),
    });
    Ok(Report {
        name: "map".into(),
        markdown: md,
        files,
        counterexamples,
        json,
        batch: None,
    })
}

/// The `--sweep` value that plays `sweeps`.
pub(crate) fn sweep_flag(sweeps: &[SweepKind]) -> &'static str {
    match sweeps {
        [SweepKind::Default] => "default",
        [SweepKind::Paper] => "paper",
        _ => "both",
    }
}

/// Per (cell, sweep): capture rate and median interception time.
pub type CellValues = Vec<(usize, SweepKind, Option<f64>, Option<f64>)>;

fn results_view(results: &[CellResult]) -> CellValues {
    results
        .iter()
        .map(|r| {
            (
                r.cell,
                r.sweep,
                r.figures.capture_rate,
                r.figures.interception_time_s.median,
            )
        })
        .collect()
}

/// The heatmap: a column per sweep; top row capture probability, bottom row median
/// interception time.
pub fn heatmap_svg(
    scenario: &Scenario,
    cells: &[Cell],
    values: &CellValues,
    sweeps: &[SweepKind],
) -> String {
    let (lo, hi) = bounds(&scenario.vertices);
    let scale = 60.0;
    let (pw, ph) = ((hi[0] - lo[0]) * scale, (hi[1] - lo[1]) * scale);
    let (left, top, gap_x, gap_y) = (30.0, 60.0, 40.0, 95.0);
    let cols = sweeps.len().max(1) as f64;
    let width = (left * 2.0 + cols * pw + (cols - 1.0) * gap_x).max(520.0);
    let height = top + 2.0 * (ph + gap_y);
    let t_max = values
        .iter()
        .filter_map(|v| v.3)
        .fold(0.0_f64, f64::max)
        .max(1.0);
    let mut doc = Svg::new(width, height);
    doc.text(
        [width / 2.0, 24.0],
        15.0,
        Anchor::Middle,
        "Paper room: outcome by the evader's start cell",
    );
    for (col, sweep) in sweeps.iter().enumerate() {
        for row in 0..2 {
            let ox = left + col as f64 * (pw + gap_x);
            let oy = top + row as f64 * (ph + gap_y) + 10.0;
            let to = |p: [f64; 2]| [ox + (p[0] - lo[0]) * scale, oy + (hi[1] - p[1]) * scale];
            doc.text(
                [ox, oy - 8.0],
                12.0,
                Anchor::Start,
                &format!(
                    "{} sweep: {}",
                    sweep.as_str(),
                    if row == 0 {
                        "capture probability"
                    } else {
                        "median interception time (s)"
                    }
                ),
            );
            for (ci, cell) in cells.iter().enumerate() {
                let corner = to([
                    cell.centre[0] - cell.size[0] / 2.0,
                    cell.centre[1] + cell.size[1] / 2.0,
                ]);
                let rect = [
                    corner[0],
                    corner[1],
                    cell.size[0] * scale,
                    cell.size[1] * scale,
                ];
                let v = values.iter().find(|v| v.0 == ci && v.1 == *sweep);
                let (fill, label) = match (v, row) {
                    (None, _) => ("#dddddd".to_string(), String::new()),
                    (Some(v), 0) => (
                        v.2.map_or("#ffffff".into(), svg::red_yellow_green),
                        v.2.filter(|x| *x < 1.0)
                            .map_or(String::new(), |x| format!("{:.0}", 100.0 * x)),
                    ),
                    (Some(v), _) => (
                        v.3.map_or("#ffffff".into(), |t| svg::sequential_blue(t / t_max)),
                        v.3.map_or("–".into(), |t| format!("{t:.0}")),
                    ),
                };
                doc.rect(rect, &fill, Some("#ffffff"), "");
                if !label.is_empty() {
                    let dark = row == 1 && v.and_then(|v| v.3).is_some_and(|t| t / t_max > 0.55);
                    doc.text_styled(
                        [rect[0] + rect[2] / 2.0, rect[1] + rect[3] / 2.0 + 3.5],
                        9.0,
                        Anchor::Middle,
                        &label,
                        if dark { "#ffffff" } else { "#222222" },
                        "",
                    );
                }
            }
            let outline: Vec<[f64; 2]> = scenario.vertices.iter().map(|v| to(*v)).collect();
            doc.path(&outline, true, "#222222", 2.0, "none");
            doc.line(
                to(scenario.gate[0]),
                to(scenario.gate[1]),
                svg::GATE_COLOUR,
                6.0,
                "",
            );
            for s in scenario.pursuer_starts() {
                doc.circle(to([s[0], s[1]]), 3.5, "#000000", None);
            }
            let bar_y = oy + ph + 30.0;
            if row == 0 {
                svg::colour_bar(
                    &mut doc,
                    [ox, bar_y, pw.min(260.0), 10.0],
                    svg::red_yellow_green,
                    [0.0, 1.0],
                    "capture probability (numbers: % where below 100)",
                );
            } else {
                svg::colour_bar(
                    &mut doc,
                    [ox, bar_y, pw.min(260.0), 10.0],
                    svg::sequential_blue,
                    [0.0, t_max],
                    "median interception time (s)",
                );
            }
        }
    }
    doc.finish()
}
