//! `pegsim study table1`: both sweeps over N paper-scenario games, beside the paper's Table 1.
//!
//! The paper's "interception time" has two readings (STRATEGY.md section 2): **A**, from the
//! first detection to the capture (the phases its distances are measured over), and **B**, the
//! whole game time. The page shows both, and says which one our figures match and whether the
//! paper-literal sweep lands inside the paper's range by either. The games are exactly those of
//! `pegsim batch --scenario paper --runs N --seed S --sweep both`.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{Scenario, SweepKind};
use pegsim_world::recording::Recording;
use pegsim_world::{Frame, GameSummary};

mod histogram;
use super::svg;
pub use histogram::histogram_svg;

use super::{
    counter, fmt_opt, md_table, median_index, provenance, with_sweep, Common, Figures, Report,
};
use crate::batch::{self, BatchSpec, GameRow, Shard, BATCH_FORMAT};
use crate::stats::Spread;

/// Games per sweep by default.
pub const DEFAULT_RUNS: u64 = 1000;

/// One row of the paper's Table 1, as published.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperRow {
    /// The paper's scenario label.
    pub scenario: &'static str,
    /// Its "interception time", seconds.
    pub interception_time_s: f64,
    /// Evader's distance in the pursuit and capture phases, metres.
    pub evader_m: f64,
    /// P1, P2, P3's distances, metres.
    pub pursuers_m: [f64; 3],
}

/// **The paper's published values** (Table 1, copied from STRATEGY.md section 2): reference data
/// for display beside our figures. They are never used in a test assertion.
// P3's 6.28 m in row 3 is a distance, not an approximation of τ.
#[allow(clippy::approx_constant)]
pub const PAPER_TABLE1: [PaperRow; 8] = [
    PaperRow {
        scenario: "1 (Fig. 7)",
        interception_time_s: 21.3,
        evader_m: 9.64,
        pursuers_m: [8.52, 7.86, 6.61],
    },
    PaperRow {
        scenario: "2 (Fig. 8)",
        interception_time_s: 13.1,
        evader_m: 5.13,
        pursuers_m: [4.48, 4.91, 4.23],
    },
    PaperRow {
        scenario: "3",
        interception_time_s: 16.8,
        evader_m: 7.46,
        pursuers_m: [6.80, 7.23, 6.28],
    },
    PaperRow {
        scenario: "4",
        interception_time_s: 20.6,
        evader_m: 9.31,
        pursuers_m: [7.54, 8.04, 6.90],
    },
    PaperRow {
        scenario: "5",
        interception_time_s: 19.9,
        evader_m: 8.85,
        pursuers_m: [7.77, 7.29, 7.53],
    },
    PaperRow {
        scenario: "6",
        interception_time_s: 24.2,
        evader_m: 10.49,
        pursuers_m: [8.38, 7.91, 7.48],
    },
    PaperRow {
        scenario: "7",
        interception_time_s: 22.7,
        evader_m: 9.76,
        pursuers_m: [8.62, 8.68, 9.47],
    },
    PaperRow {
        scenario: "8",
        interception_time_s: 25.6,
        evader_m: 11.43,
        pursuers_m: [9.79, 10.24, 10.68],
    },
];

/// The paper's eight interception times.
pub fn paper_times() -> Vec<f64> {
    PAPER_TABLE1.iter().map(|r| r.interception_time_s).collect()
}

fn paper_mean(f: impl Fn(&PaperRow) -> f64) -> f64 {
    PAPER_TABLE1.iter().map(f).sum::<f64>() / PAPER_TABLE1.len() as f64
}

/// Share of `values` inside `[lo, hi]`.
fn share_in(values: &[f64], lo: f64, hi: f64) -> Option<f64> {
    (!values.is_empty()).then(|| {
        values.iter().filter(|v| **v >= lo && **v <= hi).count() as f64 / values.len() as f64
    })
}

/// The games of one sweep, in index order.
fn of_sweep(rows: &[GameRow], sweep: SweepKind) -> Vec<&GameRow> {
    rows.iter()
        .filter(|r| r.summary.sweep == sweep.as_str())
        .collect()
}

/// The captured games of `rows` sorted by interception time (then index).
fn by_interception(rows: &[&GameRow]) -> Vec<(f64, u64, GameSummary)> {
    let mut v: Vec<(f64, u64, GameSummary)> = rows
        .iter()
        .filter(|r| r.summary.outcome == "captured")
        .filter_map(|r| {
            r.summary
                .interception_time_s
                .map(|t| (t, r.index, r.summary.clone()))
        })
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    v
}

/// Re-play a game with a recording sink and draw it; also whether its trajectory hash is the
/// batch row's.
pub fn trajectory_svg(scenario: &Scenario, g: &GameSummary) -> anyhow::Result<(String, bool)> {
    let s = with_sweep(scenario, super::sweep_of(&g.sweep));
    let header = crate::inproc::header(&s, g.seed);
    let mut frames: Vec<Frame> = Vec::new();
    let again = crate::inproc::simulate(s, g.seed, &mut frames)?;
    let recording = Recording {
        header,
        frames,
        torn: None,
    };
    let svg = crate::plot::trajectories_svg(&recording)?;
    Ok((svg, again.trajectory_hash == g.trajectory_hash))
}

/// One column of the main table.
struct Column {
    figures: Figures,
    interception: Vec<f64>,
    game_time: Vec<f64>,
}

fn spread_rows(rows: &mut Vec<Vec<String>>, label: &str, cols: &[&Spread], paper: Option<&Spread>) {
    type Pick = fn(&Spread) -> Option<f64>;
    let pick: [(&str, Pick); 6] = [
        ("min", |s| s.min),
        ("p10", |s| s.p10),
        ("median", |s| s.median),
        ("mean", |s| s.mean),
        ("p90", |s| s.p90),
        ("max", |s| s.max),
    ];
    for (name, f) in pick {
        let mut r = vec![format!("{label} {name}")];
        for c in cols {
            r.push(fmt_opt(f(c), 2));
        }
        r.push(paper.map_or("–".into(), |p| fmt_opt(f(p), 2)));
        rows.push(r);
    }
}

/// Run the study: `runs` games per sweep of the paper scenario.
pub fn study(runs: u64, common: &Common) -> anyhow::Result<Report> {
    let scenario = Scenario::paper();
    let sweeps = [SweepKind::Default, SweepKind::Paper];
    let spec = BatchSpec {
        format: BATCH_FORMAT,
        scenario_toml: scenario.to_toml(),
        scenario: scenario.name.clone(),
        seed: common.seed,
        runs,
        sweeps: sweeps.to_vec(),
        shard: Shard::WHOLE,
    };
    let progress = common.progress("table1");
    let rows = batch::run(&spec, &scenario, common.jobs, &progress, None)?;

    let paper = paper_times();
    let (p_lo, p_hi) = (
        paper.iter().copied().fold(f64::INFINITY, f64::min),
        paper.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let paper_spread = Spread::of(&paper);
    let paper_evader = paper_mean(|r| r.evader_m);
    let paper_speed: Vec<f64> = PAPER_TABLE1
        .iter()
        .map(|r| r.evader_m / r.interception_time_s)
        .collect();
    let paper_speed_spread = Spread::of(&paper_speed);

    let mut columns = Vec::new();
    let mut counterexamples = Vec::new();
    for sweep in sweeps {
        let games = of_sweep(&rows, sweep);
        let figures = Figures::of(games.iter().map(|r| &r.summary));
        let captured = by_interception(&games);
        counterexamples.extend(counter::collect(
            "table1",
            "paper-room",
            &with_sweep(&scenario, sweep),
            games.iter().map(|r| &r.summary),
        )?);
        columns.push(Column {
            figures,
            interception: captured.iter().map(|c| c.0).collect(),
            game_time: captured.iter().map(|c| c.2.game_time_s).collect(),
        });
    }

    // The main table.
    let mut t: Vec<Vec<String>> = Vec::new();
    let f = |k: usize| &columns[k].figures;
    let row = |name: &str, a: String, b: String, p: String| vec![name.to_string(), a, b, p];
    t.push(row(
        "games",
        f(0).runs.to_string(),
        f(1).runs.to_string(),
        "8".into(),
    ));
    t.push(row(
        "captured / escaped / timeout",
        format!("{} / {} / {}", f(0).captured, f(0).escaped, f(0).timeout),
        format!("{} / {} / {}", f(1).captured, f(1).escaped, f(1).timeout),
        "8 / – / –".into(),
    ));
    t.push(row(
        "capture rate [Wilson 95 % CI]",
        f(0).rate_cell(),
        f(1).rate_cell(),
        "–".into(),
    ));
    t.push(row(
        "never detected (of which escaped)",
        format!("{} ({})", f(0).never_detected, f(0).escaped_unseen),
        format!("{} ({})", f(1).never_detected, f(1).escaped_unseen),
        "–".into(),
    ));
    spread_rows(
        &mut t,
        "A: interception time, detection → capture (s)",
        &[&f(0).interception_time_s, &f(1).interception_time_s],
        Some(&paper_spread),
    );
    spread_rows(
        &mut t,
        "B: game time, start → capture (s)",
        &[&f(0).game_time_s, &f(1).game_time_s],
        Some(&paper_spread),
    );
    t.push(row(
        "first detection at (s), median",
        fmt_opt(f(0).detection_time_s.median, 2),
        fmt_opt(f(1).detection_time_s.median, 2),
        "–".into(),
    ));
    let names = ["evader", "P1", "P2", "P3"];
    for (k, name) in names.iter().enumerate() {
        let paper_d = if k == 0 {
            paper_evader
        } else {
            paper_mean(|r| r.pursuers_m[k - 1])
        };
        t.push(row(
            &format!("mean distance {name}, pursuit + capture (m)"),
            fmt_opt(f(0).mean_distance_m[k], 2),
            fmt_opt(f(1).mean_distance_m[k], 2),
            format!("{paper_d:.2}"),
        ));
    }
    let speed_cell = |s: &Spread| match (s.median, s.min, s.max) {
        (Some(m), Some(lo), Some(hi)) => format!("{m:.3} ({lo:.3}–{hi:.3})"),
        _ => "–".into(),
    };
    t.push(row(
        "evader distance / interception time (m/s), median (min–max)",
        speed_cell(&f(0).evader_speed_m_per_s),
        speed_cell(&f(1).evader_speed_m_per_s),
        speed_cell(&paper_speed_spread),
    ));
    let pct = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:.1} %", 100.0 * x));
    t.push(row(
        &format!("captured games with A in the paper's {p_lo:.1}–{p_hi:.1} s"),
        pct(share_in(&columns[0].interception, p_lo, p_hi)),
        pct(share_in(&columns[1].interception, p_lo, p_hi)),
        "100 %".into(),
    ));
    t.push(row(
        &format!("captured games with B in the paper's {p_lo:.1}–{p_hi:.1} s"),
        pct(share_in(&columns[0].game_time, p_lo, p_hi)),
        pct(share_in(&columns[1].game_time, p_lo, p_hi)),
        "100 %".into(),
    ));
    let cond = |x: &Figures| {
        format!(
            "held {} (captured {}), not held {} (captured {})",
            x.held, x.held_captured, x.not_held, x.not_held_captured
        )
    };
    t.push(row(
        "sufficient condition at detection",
        cond(f(0)),
        cond(f(1)),
        "–".into(),
    ));
    let cx_count = |sweep: SweepKind| {
        counterexamples
            .iter()
            .filter(|c: &&counter::Counterexample| c.summary.sweep == sweep.as_str())
            .count()
    };
    t.push(row(
        "counterexamples (held, escaped)",
        cx_count(SweepKind::Default).to_string(),
        cx_count(SweepKind::Paper).to_string(),
        "–".into(),
    ));
    let header = [
        "statistic",
        "ours: default sweep (lanes)",
        "ours: paper sweep (zig-zag as read)",
        "paper's Table 1 (published, 8 games)",
    ];

    // The figures.
    let series = vec![
        (
            "default sweep",
            svg::PALETTE[0],
            columns[0].interception.clone(),
            columns[0].game_time.clone(),
        ),
        (
            "paper sweep",
            svg::PALETTE[1],
            columns[1].interception.clone(),
            columns[1].game_time.clone(),
        ),
    ];
    let mut files = vec![(
        "table1-histogram.svg".to_string(),
        histogram_svg(&series, &paper),
    )];
    let mut shown = Vec::new();
    for sweep in sweeps {
        let games = of_sweep(&rows, sweep);
        let captured = by_interception(&games);
        let picks = [
            ("median", median_index(captured.len()).map(|i| &captured[i])),
            ("slowest", captured.last()),
        ];
        for (what, pick) in picks {
            let Some((t_int, index, g)) = pick else {
                continue;
            };
            let (svg_text, same) = trajectory_svg(&scenario, g)?;
            let name = format!("table1-{what}-{}.svg", sweep.as_str());
            shown.push(format!(
                "- `{name}`: the {what} captured game of the {} sweep by interception time — game {index}, seed {}, interception {t_int:.2} s, game time {:.2} s, sufficient condition {}; re-simulated with a recording sink, trajectory hash {} the batch row's.",
                sweep.as_str(),
                g.seed,
                g.game_time_s,
                g.sufficient_condition.map_or("–", |b| if b { "held" } else { "did not hold" }),
                if same { "equal to" } else { "DIFFERENT from" }
            ));
            files.push((name, svg_text));
        }
    }

    // The readings.
    let pm = paper_spread.mean.unwrap_or(f64::NAN);
    let mut readings = String::new();
    for (k, sweep) in sweeps.iter().enumerate() {
        let c = &columns[k].figures;
        let (a, b) = (c.interception_time_s.median, c.game_time_s.median);
        let verdict = match (a, b) {
            (Some(a), Some(b)) => {
                let nearer = if (a - pm).abs() <= (b - pm).abs() {
                    "A"
                } else {
                    "B"
                };
                let inside = |v: f64| {
                    if v >= p_lo && v <= p_hi {
                        "inside"
                    } else {
                        "outside"
                    }
                };
                format!(
                    "median by reading A {a:.2} s ({}), by reading B {b:.2} s ({}) the paper's {p_lo:.1}–{p_hi:.1} s; the paper's mean is {pm:.2} s, so reading **{nearer}** is the one our median matches.",
                    inside(a),
                    inside(b)
                )
            }
            _ => "no captured game.".into(),
        };
        readings += &format!("- **{} sweep**: {verdict}\n", sweep.as_str());
    }
    let ours_e = columns[1].figures.mean_distance_m[0];
    let ours_speed = columns[1].figures.evader_speed_m_per_s.median;
    let vmax = scenario.params.max_speed;
    readings += &format!(
        "- Distances: the paper's evader covers {paper_evader:.2} m on average in its pursuit and capture phases, {:.3}–{:.3} m/s of its interception time, close to Vmax = {vmax} m/s: over whatever span the paper timed, its evader kept running, and its distances and times span the same phases. Ours covers {} m (paper sweep), a median {} m/s of reading A, {} of Vmax: our evader is slowed or stopped for much of the pursuit, so our distances are shorter than the paper's by either reading, and the distances cannot decide between the readings.\n",
        paper_speed_spread.min.unwrap_or(f64::NAN),
        paper_speed_spread.max.unwrap_or(f64::NAN),
        fmt_opt(ours_e, 2),
        fmt_opt(ours_speed, 3),
        ours_speed.map_or("–".into(), |v| format!("{:.0} %", 100.0 * v / vmax)),
    );

    // The paper's rows, as published.
    let paper_rows: Vec<Vec<String>> = PAPER_TABLE1
        .iter()
        .map(|r| {
            vec![
                r.scenario.to_string(),
                format!("{:.1}", r.interception_time_s),
                format!("{:.2}", r.evader_m),
                format!("{:.2}", r.pursuers_m[0]),
                format!("{:.2}", r.pursuers_m[1]),
                format!("{:.2}", r.pursuers_m[2]),
                format!("{:.3}", r.evader_m / r.interception_time_s),
            ]
        })
        .collect();

    let mut md = format!(
        "## Table 1: the paper scenario, {runs} games per sweep\n\n\
         Room 6.5 m × 5.5 m, gate 1 m at a corner, D = 1 m, Vmax = 0.5 m/s, random evader start \
         (at least D from every pursuer), timeout 120 s. Both sweeps play the same seeds \
         (`pegsim batch --scenario paper --runs {runs} --seed {seed} --sweep both` plays exactly \
         these games). Interception and game times are over captured games; distances are the \
         mean over captured games of each robot's distance in the pursuit and capture phases.\n\n",
        seed = common.seed
    );
    md += &md_table(&header, &t);
    md += "\nThe paper's column gives the spread of its eight published interception times in both the A and the B rows: they are one set of values, to be compared with whichever reading is right.\n\n";
    md += "### Which reading of \"interception time\"\n\n";
    md += &readings;
    md += "\n### The paper's published Table 1 (reference values, not ours)\n\n";
    md += "Copied from STRATEGY.md section 2 (the paper's Sec. 5); the last column is computed from the two before it.\n\n";
    md += &md_table(
        &[
            "paper's scenario",
            "interception time (s)",
            "evader (m)",
            "P1 (m)",
            "P2 (m)",
            "P3 (m)",
            "evader m / s",
        ],
        &paper_rows,
    );
    md += "\n### Figures\n\n- `table1-histogram.svg`: histograms of readings A and B for both sweeps; red ticks: the paper's eight values; shaded: the paper's range.\n";
    for s in &shown {
        md += s;
        md.push('\n');
    }
    md += "\n";
    let all = Figures::of(rows.iter().map(|r| &r.summary));
    md += &counter::section(&counterexamples, &all, "table1");
    md += "\n";
    md += &provenance(
        &format!("pegsim study table1 --runs {runs} --seed {}", common.seed),
        common,
    );

    let csv = super::csv(
        &[
            "statistic",
            "default_sweep",
            "paper_sweep",
            "paper_published",
        ],
        &t,
    );
    files.push(("table1.csv".into(), csv));
    for c in &counterexamples {
        files.push((c.path(), c.toml.clone()));
    }
    files.insert(0, ("table1.md".into(), md.clone()));
    let json = serde_json::json!({
        "study": "table1",
        "runs": runs,
        "seed": common.seed,
        "default": columns[0].figures,
        "paper": columns[1].figures,
        "counterexamples": counterexamples.iter().map(|c| c.path()).collect::<Vec<_>>(),
    });
    Ok(Report {
        name: "table1".into(),
        markdown: md,
        files,
        counterexamples,
        json,
        batch: Some((spec, rows)),
    })
}
