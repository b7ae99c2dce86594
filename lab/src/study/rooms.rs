//! `pegsim study rooms`: random convex rooms from a seeded generator ([`random_room`], in
//! `rooms/generator.rs`), K rooms × N games, their figures, the scatter of capture rate by area
//! and the shapes drawn.

use pegsim_interfaces::scenario::Scenario;
use pegsim_world::GameSummary;

mod generator;
use generator::dist;
pub use generator::{
    convex_hull, polygon_area, random_room, room_seed, SplitMix, AREA_RANGE, GATE_WIDTH,
};

use super::svg::{self, Anchor, Panel, Series, Svg};
use super::{counter, fmt_opt, md_table, median_cell, provenance, Col, Common, Figures, Report};
use crate::batch::{self, BatchSpec, Shard, BATCH_FORMAT};

/// The figures' columns of `rooms.csv`, after the room's own.
const ROOMS_COLUMNS: [Col; 12] = [
    Col::Games,
    Col::Captured,
    Col::Escaped,
    Col::Timeout,
    Col::EscapedUnseen,
    Col::CaptureRate,
    Col::Ci95Lo,
    Col::Ci95Hi,
    Col::InterceptionMedian,
    Col::GameTimeMedian,
    Col::Held,
    Col::HeldEscaped,
];

/// Games per room and sweep by default.
pub const DEFAULT_RUNS: u64 = 25;
/// The rooms study's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoomsConfig {
    /// Number of rooms.
    pub rooms: u32,
    /// Games per room and sweep.
    pub runs: u64,
}

/// One room's results.
struct RoomResult {
    index: u32,
    seed: u64,
    scenario: Scenario,
    area: f64,
    by_sweep: Vec<(String, Figures)>,
}

/// Run the study.
pub fn study(cfg: &RoomsConfig, common: &Common) -> anyhow::Result<Report> {
    let runs = cfg.runs.max(1);
    let mut results = Vec::new();
    let mut counterexamples = Vec::new();
    let mut all_games: Vec<GameSummary> = Vec::new();
    let mut files = Vec::new();
    for k in 0..cfg.rooms.max(1) {
        let seed = room_seed(common.seed, k);
        let mut scenario = random_room(seed)?;
        scenario.name = format!("room-{k:02}");
        scenario.source.name = Some(scenario.name.clone());
        let spec = BatchSpec {
            format: BATCH_FORMAT,
            scenario_toml: scenario.to_toml(),
            scenario: scenario.name.clone(),
            seed: common.seed,
            runs,
            sweeps: common.sweeps.clone(),
            shard: Shard::WHOLE,
        };
        let label = format!("room {k}");
        let progress = common.progress(&label);
        let rows = batch::run(&spec, &scenario, common.jobs, &progress, None)?;
        let by_sweep = common
            .sweeps
            .iter()
            .map(|s| {
                (
                    s.as_str().to_string(),
                    Figures::of(
                        rows.iter()
                            .map(|r| &r.summary)
                            .filter(|g| g.sweep == s.as_str()),
                    ),
                )
            })
            .collect();
        counterexamples.extend(counter::collect(
            "rooms",
            &format!("room-{k:02}"),
            &scenario,
            rows.iter().map(|r| &r.summary),
        )?);
        all_games.extend(rows.into_iter().map(|r| r.summary));
        files.push((
            format!("rooms/room-{k:02}.toml"),
            format!(
                "# room {k} of `pegsim study rooms --seed {}` (generator seed {seed}); its games: pegsim batch --scenario THIS_FILE --runs {runs} --seed {}\n{}",
                common.seed,
                common.seed,
                scenario.to_toml()
            ),
        ));
        results.push(RoomResult {
            index: k,
            seed,
            area: polygon_area(&scenario.vertices),
            scenario,
            by_sweep,
        });
    }

    let mut md = format!(
        "## Random convex rooms\n\n\
         {} rooms from the seeded generator (5–10 points on a jittered ellipse, convex hull, area \
         {:.0}–{:.0} m², a {GATE_WIDTH} m gate on a random edge ≥ 2 m); {runs} games per room and sweep, \
         random evader starts, the paper's robots (D = 1 m). Each room is saved as `rooms/room-KK.toml`.\n\n",
        results.len(),
        AREA_RANGE[0],
        AREA_RANGE[1]
    );
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for r in &results {
        let gate_edge = r.scenario.gate_edge;
        let n = r.scenario.vertices.len();
        let edge_len = dist(
            r.scenario.vertices[gate_edge],
            r.scenario.vertices[(gate_edge + 1) % n],
        );
        let (lo, hi) = r.scenario.vertices.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), p| {
                (
                    [lo[0].min(p[0]), lo[1].min(p[1])],
                    [hi[0].max(p[0]), hi[1].max(p[1])],
                )
            },
        );
        for (sweep, f) in &r.by_sweep {
            rows.push(vec![
                format!("[{:02}](rooms/room-{:02}.toml)", r.index, r.index),
                n.to_string(),
                format!("{:.1}", r.area),
                format!("{:.1} × {:.1}", hi[0] - lo[0], hi[1] - lo[1]),
                format!("{edge_len:.1}"),
                sweep.clone(),
                format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
                f.escaped_unseen.to_string(),
                f.rate_cell(),
                median_cell(&f.interception_time_s),
                format!("{} ({} captured)", f.held, f.held_captured),
            ]);
            let mut row = vec![
                r.index.to_string(),
                r.seed.to_string(),
                n.to_string(),
                format!("{:.3}", r.area),
                format!("{edge_len:.3}"),
                sweep.clone(),
            ];
            row.extend(f.cells(&ROOMS_COLUMNS));
            csv_rows.push(row);
        }
    }
    md += &md_table(
        &[
            "room",
            "vertices",
            "area (m²)",
            "extent (m)",
            "gate edge (m)",
            "sweep",
            "captured / escaped / timeout",
            "escaped unseen",
            "capture rate [95 % CI]",
            "interception (s), median (p10–p90)",
            "suff. held (captured)",
        ],
        &rows,
    );
    // By area band.
    let mut band_rows = Vec::new();
    let bands = [
        (20.0, 30.0),
        (30.0, 40.0),
        (40.0, 50.0),
        (50.0, 60.0 + 1e-9),
    ];
    for sweep in &common.sweeps {
        for (lo, hi) in bands {
            let games: Vec<&GameSummary> = all_games
                .iter()
                .filter(|g| g.sweep == sweep.as_str())
                .filter(|g| {
                    results
                        .iter()
                        .find(|r| r.scenario.name == g.scenario)
                        .is_some_and(|r| r.area >= lo && r.area < hi)
                })
                .collect();
            let rooms = results
                .iter()
                .filter(|r| r.area >= lo && r.area < hi)
                .count();
            let f = Figures::of(games.iter().copied());
            band_rows.push(vec![
                sweep.as_str().to_string(),
                format!("{lo:.0}–{:.0}", hi.floor()),
                rooms.to_string(),
                f.runs.to_string(),
                format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
                f.escaped_unseen.to_string(),
                f.rate_cell(),
                median_cell(&f.interception_time_s),
            ]);
        }
        let f = Figures::of(all_games.iter().filter(|g| g.sweep == sweep.as_str()));
        band_rows.push(vec![
            sweep.as_str().to_string(),
            "all".into(),
            results.len().to_string(),
            f.runs.to_string(),
            format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
            f.escaped_unseen.to_string(),
            f.rate_cell(),
            median_cell(&f.interception_time_s),
        ]);
    }
    md += "\n**By area**\n\n";
    md += &md_table(
        &[
            "sweep",
            "area (m²)",
            "rooms",
            "games",
            "captured / escaped / timeout",
            "escaped unseen",
            "capture rate [95 % CI]",
            "interception (s), median (p10–p90)",
        ],
        &band_rows,
    );
    md += "\nFigures: `rooms.svg` (capture rate against room area, Wilson 95 % bars), `rooms-shapes.svg` (the rooms, gate in amber).\n\n";
    md += &counter::section(&counterexamples, &Figures::of(&all_games), "rooms");
    md += "\n";
    md += &provenance(
        &format!(
            "pegsim study rooms --rooms {} --runs {runs} --seed {} --sweep {}",
            cfg.rooms.max(1),
            common.seed,
            super::map::sweep_flag(&common.sweeps)
        ),
        common,
    );
    let csv = super::csv(
        &[
            "room",
            "generator_seed",
            "vertices",
            "area_m2",
            "gate_edge_m",
            "sweep",
        ]
        .into_iter()
        .chain(Col::names(&ROOMS_COLUMNS))
        .collect::<Vec<_>>(),
        &csv_rows,
    );
    files.insert(0, ("rooms.md".into(), md.clone()));
    files.insert(1, ("rooms.csv".into(), csv));
    files.insert(2, ("rooms.svg".into(), scatter(&results, &common.sweeps)));
    files.insert(3, ("rooms-shapes.svg".into(), shapes(&results)));
    for c in &counterexamples {
        files.push((c.path(), c.toml.clone()));
    }
    let json = serde_json::json!({
        "study": "rooms",
        "rooms": results.iter().map(|r| serde_json::json!({
            "index": r.index,
            "generator_seed": r.seed,
            "area_m2": r.area,
            "vertices": r.scenario.vertices,
            "gate": r.scenario.gate,
            "by_sweep": r.by_sweep.iter().map(|(s, f)| (s.clone(), serde_json::to_value(f).unwrap_or_default())).collect::<serde_json::Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "runs": runs,
        "seed": common.seed,
        "counterexamples": counterexamples.iter().map(|c| c.path()).collect::<Vec<_>>(),
    });
    Ok(Report {
        name: "rooms".into(),
        markdown: md,
        files,
        counterexamples,
        json,
        batch: None,
    })
}

fn scatter(results: &[RoomResult], sweeps: &[pegsim_interfaces::scenario::SweepKind]) -> String {
    let series: Vec<Series> = sweeps
        .iter()
        .enumerate()
        .map(|(k, s)| Series {
            label: format!("{} sweep", s.as_str()),
            colour: svg::PALETTE[k % svg::PALETTE.len()].to_string(),
            points: results
                .iter()
                .filter_map(|r| {
                    let (_, f) = r.by_sweep.iter().find(|(n, _)| n == s.as_str())?;
                    let c = f.capture_rate?;
                    let [lo, hi] = f.capture_rate_ci95?;
                    Some([r.area, 100.0 * c, 100.0 * lo, 100.0 * hi])
                })
                .collect(),
        })
        .collect();
    let y_lo = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p[2]))
        .fold(100.0_f64, f64::min);
    let y_lo = ((y_lo - 2.0) / 10.0).floor().max(0.0) * 10.0;
    let time: Vec<Series> = sweeps
        .iter()
        .enumerate()
        .map(|(k, s)| Series {
            label: format!("{} sweep", s.as_str()),
            colour: svg::PALETTE[k % svg::PALETTE.len()].to_string(),
            points: results
                .iter()
                .filter_map(|r| {
                    let (_, f) = r.by_sweep.iter().find(|(n, _)| n == s.as_str())?;
                    let t = &f.interception_time_s;
                    Some([r.area, t.median?, t.p10?, t.p90?])
                })
                .collect(),
        })
        .collect();
    let t_hi = time
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p[3]))
        .fold(1.0_f64, f64::max)
        * 1.1;
    svg::line_plot(
        "Random convex rooms: capture rate against room area",
        "room area (m²)",
        [AREA_RANGE[0] - 2.0, AREA_RANGE[1] + 2.0],
        &svg::nice_ticks(AREA_RANGE[0], AREA_RANGE[1], 8),
        &[
            Panel {
                title: "capture rate (%), one point per room, Wilson 95 % interval",
                y_label: "capture rate (%)",
                y_range: [y_lo, 101.0],
                series: &series,
            },
            Panel {
                title: "interception time (s), median with p10–p90",
                y_label: "interception time (s)",
                y_range: [0.0, t_hi],
                series: &time,
            },
        ],
        false,
        "",
    )
}

fn shapes(results: &[RoomResult]) -> String {
    let cols = 5usize;
    let cell = 150.0;
    let rows = results.len().div_ceil(cols).max(1);
    let width = cols as f64 * cell + 20.0;
    let height = rows as f64 * (cell + 20.0) + 40.0;
    let mut doc = Svg::new(width, height);
    doc.text(
        [width / 2.0, 22.0],
        14.0,
        Anchor::Middle,
        "The random rooms (same scale; gate in amber; label: room, area, capture rate per sweep)",
    );
    let extent = results
        .iter()
        .flat_map(|r| r.scenario.vertices.iter())
        .fold(1.0_f64, |m, p| m.max(p[0]).max(p[1]));
    let scale = (cell - 20.0) / extent;
    for (i, r) in results.iter().enumerate() {
        let ox = 10.0 + (i % cols) as f64 * cell;
        let oy = 40.0 + (i / cols) as f64 * (cell + 20.0);
        let to = |p: [f64; 2]| [ox + 10.0 + p[0] * scale, oy + cell - 10.0 - p[1] * scale];
        let outline: Vec<[f64; 2]> = r.scenario.vertices.iter().map(|v| to(*v)).collect();
        doc.path(&outline, true, "#222222", 1.5, "#f6f6f6");
        doc.line(
            to(r.scenario.gate[0]),
            to(r.scenario.gate[1]),
            svg::GATE_COLOUR,
            4.0,
            "",
        );
        let rates: Vec<String> = r
            .by_sweep
            .iter()
            .map(|(_, f)| fmt_opt(f.capture_rate.map(|c| 100.0 * c), 0))
            .collect();
        doc.text(
            [ox + cell / 2.0, oy + cell + 8.0],
            10.0,
            Anchor::Middle,
            &format!("{:02}: {:.0} m², {} %", r.index, r.area, rates.join(" / ")),
        );
    }
    doc.finish()
}
