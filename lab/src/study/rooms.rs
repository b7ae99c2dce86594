//! `pegsim study rooms`: random convex rooms from a seeded generator, K rooms × N games.
//!
//! The generator ([`random_room`]): 5–10 points at sorted random angles on an ellipse (aspect
//! 1–2, random orientation) with radii jittered to 75–100 %, their convex hull (vertices joined
//! where an edge is shorter than 0.4 m), scaled to a random area in 20–60 m², moved to the
//! positive quadrant and rounded to the millimetre; a 1 m gate at a random place on a random
//! edge at least 2 m long, 0.5 m or more from its ends. A draw the scenario validator refuses is
//! drawn again from the same stream, so a seed always gives the same room and every room
//! returned validates.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{Scenario, ScenarioError};
use pegsim_world::GameSummary;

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
/// Areas drawn from this range (m²).
pub const AREA_RANGE: [f64; 2] = [20.0, 60.0];
/// Gate width (m).
pub const GATE_WIDTH: f64 = 1.0;
/// The gate keeps this far from the ends of its edge (m).
const GATE_MARGIN: f64 = 0.5;
/// Hull edges shorter than this are merged away (m).
const MIN_EDGE: f64 = 0.4;
/// Draws before giving up (never reached in practice).
const MAX_DRAWS: u32 = 10_000;

/// The rooms study's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoomsConfig {
    /// Number of rooms.
    pub rooms: u32,
    /// Games per room and sweep.
    pub runs: u64,
}

/// A small, portable random number generator (splitmix64).
#[derive(Debug, Clone)]
pub struct SplitMix(u64);

impl SplitMix {
    /// Seeded.
    pub fn new(seed: u64) -> SplitMix {
        SplitMix(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in 0..n (n ≥ 1).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n.saturating_sub(1))
    }
}

/// The seed of room `k` of a study seeded `seed`.
pub fn room_seed(seed: u64, k: u32) -> u64 {
    pegsim_world::agent_seed(seed ^ 0x524f_4f4d_5345_4544, k as usize)
}

fn cross3(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull, counter-clockwise, collinear points dropped (Andrew's monotone chain).
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross3(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 1e-12
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Polygon area (positive counter-clockwise).
pub fn polygon_area(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| v[i][0] * v[(i + 1) % n][1] - v[i][1] * v[(i + 1) % n][0])
        .sum::<f64>()
        / 2.0
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    pegsim_math::hypot(b[0] - a[0], b[1] - a[1])
}

/// One draw: a candidate room file (not yet validated).
fn draw(rng: &mut SplitMix, index_name: &str) -> Option<pegsim_interfaces::scenario::ScenarioFile> {
    let n = 5 + rng.below(6);
    let aspect = rng.range(1.0, 2.0);
    let rotation = rng.range(0.0, std::f64::consts::TAU);
    let mut angles: Vec<f64> = (0..n)
        .map(|_| rng.range(0.0, std::f64::consts::TAU))
        .collect();
    angles.sort_by(f64::total_cmp);
    let (s, c) = pegsim_math::sin_cos(rotation);
    let points: Vec<[f64; 2]> = angles
        .iter()
        .map(|a| {
            let r = rng.range(0.75, 1.0);
            let (sin_a, cos_a) = pegsim_math::sin_cos(*a);
            let (x, y) = (aspect * r * cos_a, r * sin_a);
            [c * x - s * y, s * x + c * y]
        })
        .collect();
    let mut hull = convex_hull(&points);
    if hull.len() < 3 {
        return None;
    }
    let target = rng.range(AREA_RANGE[0], AREA_RANGE[1]);
    let k = (target / polygon_area(&hull)).sqrt();
    for p in &mut hull {
        *p = [p[0] * k, p[1] * k];
    }
    // Merge away short edges (dropping a vertex keeps a convex polygon convex).
    let mut i = 0;
    while hull.len() > 3 && i < hull.len() {
        let j = (i + 1) % hull.len();
        if dist(hull[i], hull[j]) < MIN_EDGE {
            hull.remove(j);
            i = 0;
        } else {
            i += 1;
        }
    }
    let min = hull
        .iter()
        .fold([f64::INFINITY; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
    let round = |v: f64| (v * 1000.0).round() / 1000.0;
    let vertices: Vec<[f64; 2]> = hull
        .iter()
        .map(|p| [round(p[0] - min[0]), round(p[1] - min[1])])
        .collect();
    let m = vertices.len();
    let edges: Vec<usize> = (0..m)
        .filter(|&e| dist(vertices[e], vertices[(e + 1) % m]) >= GATE_WIDTH + 2.0 * GATE_MARGIN)
        .collect();
    if edges.is_empty() {
        return None;
    }
    let e = edges[rng.below(edges.len())];
    let (a, b) = (vertices[e], vertices[(e + 1) % m]);
    let len = dist(a, b);
    let t = rng.range(GATE_MARGIN, len - GATE_MARGIN - GATE_WIDTH);
    let at = |u: f64| {
        [
            a[0] + (b[0] - a[0]) * u / len,
            a[1] + (b[1] - a[1]) * u / len,
        ]
    };
    let mut file = Scenario::paper().source;
    file.name = Some(index_name.to_string());
    file.environment.vertices = vertices;
    file.environment.gate = [at(t), at(t + GATE_WIDTH)];
    Some(file)
}

/// A random convex room (module docs), deterministic for `seed`; it always validates.
pub fn random_room(seed: u64) -> Result<Scenario, ScenarioError> {
    let mut rng = SplitMix::new(seed);
    let name = format!("room-{seed:016x}");
    let mut last = ScenarioError::Parse("no room drawn".into());
    for _ in 0..MAX_DRAWS {
        let Some(file) = draw(&mut rng, &name) else {
            continue;
        };
        match Scenario::from_file(file) {
            Ok(s) => return Ok(s),
            Err(e) => last = e,
        }
    }
    Err(last)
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
