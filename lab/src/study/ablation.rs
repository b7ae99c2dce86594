//! `pegsim study ablation`: where the gap between the paper's interception times (13.1–25.6 s,
//! the evader at 0.39–0.45 m/s) and ours comes from. One row per reading of a sentence of the
//! paper that decides how long an evader survives; every row plays the same game seeds of the
//! paper scenario with the paper's zig-zag sweep (the paper-literal strategy) and changes one
//! reading (or two, where marked). No row is tuned: each is what its quoted sentence says, as
//! docs/strategy-notes.md ("Ablation") reads it.
//!
//! Each row also counts the games in which the evader stood still for more than 2 s
//! ([`crate::stillness`]) and names every one, so that no stopped evader goes unaccounted.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{EvaderStrategy, PursuerStrategy, Scenario, SweepKind};
use pegsim_world::GameSummary;

use super::baselines::Pairing;
use super::table1::paper_times;
use super::{csv_opt, md_table, median_cell, provenance, Col, Common, Figures, Job, Report};
use crate::stats::Spread;
use crate::stillness::{Still, StillnessSink};

/// The figures' columns of `ablation.csv`, after the reading's own.
fn columns() -> Vec<Col> {
    Col::with_outcomes(&[
        Col::InterceptionMedian,
        Col::InterceptionP10,
        Col::InterceptionP90,
    ])
}

/// Games per row by default.
pub const DEFAULT_RUNS: u64 = 500;

/// The paper's evader speed over its eight games (distance / interception time), median.
pub const PAPER_EVADER_SPEED: f64 = 0.444;

/// How near the paper's evader speed a row's median must be to count as "near 0.44 m/s".
pub const SPEED_TOLERANCE: f64 = 0.04;

/// One reading: what it changes, the sentence it reads, and the strategies that play it.
#[derive(Debug, Clone, Copy)]
pub struct ReadingRow {
    /// Short key (CSV, JSON).
    pub key: &'static str,
    /// What the row changes against the first.
    pub label: &'static str,
    /// The paper's sentence the reading comes from.
    pub quote: &'static str,
    /// Pursuers.
    pub pursuers: PursuerStrategy,
    /// Evader.
    pub evader: EvaderStrategy,
    /// Eqn. (1)'s ε, when the row changes it.
    pub epsilon: Option<f64>,
}

/// The rows, in table order.
pub const ROWS: [ReadingRow; 8] = [
    ReadingRow {
        key: "paper",
        label: "paper (STRATEGY.md's readings, gate-end and corner defects fixed)",
        quote: "Evader rotated by the angle θp − θe and moves linearly.",
        pursuers: PursuerStrategy::Paper,
        evader: EvaderStrategy::Paper,
        epsilon: None,
    },
    ReadingRow {
        key: "literal-turn",
        label: "evader, several pursuers seen: the printed Turn formula",
        quote: "Turn_α = {π − (max_k / 2)} − α_E. Evader rotated by the angle Turn_α and moves linearly",
        pursuers: PursuerStrategy::Paper,
        evader: EvaderStrategy::PaperLiteralTurn,
        epsilon: None,
    },
    ReadingRow {
        key: "no-slide",
        label: "evader at a wall: keeps its heading, the wall stops it",
        quote: "Evader rotated by the angle θp − θe and moves linearly.",
        pursuers: PursuerStrategy::Paper,
        evader: EvaderStrategy::PaperNoSlide,
        epsilon: None,
    },
    ReadingRow {
        key: "matched-capture",
        label: "pursuers no faster than the evader in the capture phase (Alg. 4.4)",
        quote: "the pursuer P_i moves to the point (x_r, y_r) by satisfying |V_p^i| = |V_e|",
        pursuers: PursuerStrategy::PaperMatchedCapture,
        evader: EvaderStrategy::Paper,
        epsilon: None,
    },
    ReadingRow {
        key: "matched",
        label: "pursuers no faster than the evader in pursuit and capture",
        quote: "starts following the evader by moving parallel to it … by satisfying |V_p^i| = |V_e|",
        pursuers: PursuerStrategy::PaperMatched,
        evader: EvaderStrategy::Paper,
        epsilon: None,
    },
    ReadingRow {
        key: "matched+no-slide",
        label: "both: pursuers matched in pursuit and capture, evader stopped by walls",
        quote: "(the two sentences above)",
        pursuers: PursuerStrategy::PaperMatched,
        evader: EvaderStrategy::PaperNoSlide,
        epsilon: None,
    },
    ReadingRow {
        key: "matched+literal-turn",
        label: "both: pursuers matched in pursuit and capture, printed Turn formula",
        quote: "(the two sentences above)",
        pursuers: PursuerStrategy::PaperMatched,
        evader: EvaderStrategy::PaperLiteralTurn,
        epsilon: None,
    },
    ReadingRow {
        key: "epsilon",
        label: "capture test Eqn. (1) with ε = 0.001 m instead of 0.01 m",
        quote: "ε is a very small value i.e. pursuer and evader robots are just to collide",
        pursuers: PursuerStrategy::Paper,
        evader: EvaderStrategy::Paper,
        epsilon: Some(0.001),
    },
];

impl ReadingRow {
    /// The paper scenario with the paper sweep and this reading.
    pub fn scenario(&self) -> anyhow::Result<Scenario> {
        let mut s = Pairing {
            pursuers: self.pursuers,
            sweep: Some(SweepKind::Paper),
            evader: self.evader,
        }
        .scenario();
        if let Some(eps) = self.epsilon {
            let mut file = s.source.clone();
            file.game.capture_epsilon = eps;
            s = Scenario::from_file(file)?;
        }
        Ok(s)
    }
}

/// One row's result.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RowResult {
    /// Key of the reading.
    pub key: &'static str,
    /// The common figures.
    pub figures: Figures,
    /// Mean pursuer speed (mean of the three distances / interception time), per captured game.
    pub pursuer_speed_m_per_s: Spread,
    /// Share of captured games with interception time in the paper's 13.1–25.6 s.
    pub inside_paper_range: Option<f64>,
    /// Share of captured games where every pursuer covered less distance than the evader (all
    /// eight of the paper's rows do).
    pub pursuers_below_evader: Option<f64>,
    /// Whether the paper's eight times lie inside this row's p10–p90.
    pub paper_inside_p10_p90: bool,
    /// Whether the median evader speed lies within [`SPEED_TOLERANCE`] of 0.444 m/s.
    pub evader_near_paper_speed: bool,
    /// Games (index, outcome, the still stretch) where the evader stood still over 2 s.
    pub still: Vec<(usize, String, Still)>,
}

fn row_result(key: &'static str, games: &[(GameSummary, Option<Still>)]) -> RowResult {
    let figures = Figures::of(games.iter().map(|(g, _)| g));
    let captured: Vec<&GameSummary> = games
        .iter()
        .map(|(g, _)| g)
        .filter(|g| g.outcome == "captured")
        .collect();
    let times: Vec<f64> = captured
        .iter()
        .filter_map(|g| g.interception_time_s)
        .collect();
    let share = |n: usize, of: usize| (of > 0).then(|| n as f64 / of as f64);
    let paper = paper_times();
    let (lo, hi) = paper
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
            (a.min(t), b.max(t))
        });
    let pursuer_speed: Vec<f64> = captured
        .iter()
        .filter_map(|g| match g.interception_time_s {
            Some(t) if t > 0.0 => Some(g.distances_m.pursuers.iter().sum::<f64>() / 3.0 / t),
            _ => None,
        })
        .collect();
    let i = &figures.interception_time_s;
    RowResult {
        key,
        pursuer_speed_m_per_s: Spread::of(&pursuer_speed),
        inside_paper_range: share(
            times.iter().filter(|&&t| (lo..=hi).contains(&t)).count(),
            times.len(),
        ),
        pursuers_below_evader: share(
            captured
                .iter()
                .filter(|g| {
                    g.distances_m
                        .pursuers
                        .iter()
                        .all(|&p| p < g.distances_m.evader)
                })
                .count(),
            captured.len(),
        ),
        paper_inside_p10_p90: matches!((i.p10, i.p90), (Some(a), Some(b)) if a <= lo && hi <= b),
        evader_near_paper_speed: figures
            .evader_speed_m_per_s
            .median
            .is_some_and(|m| (m - PAPER_EVADER_SPEED).abs() <= SPEED_TOLERANCE),
        still: games
            .iter()
            .enumerate()
            .filter_map(|(k, (g, s))| s.map(|s| (k, g.outcome.clone(), s)))
            .collect(),
        figures,
    }
}

/// Play `runs` games of `scenario` (seeds from `common.seed`), each with a stillness sink.
pub fn play_with_stillness(
    scenario: &Scenario,
    runs: u64,
    common: &Common,
    what: &str,
) -> anyhow::Result<Vec<(GameSummary, Option<Still>)>> {
    let jobs: Vec<Job> = (0..runs)
        .map(|i| Job {
            scenario: 0,
            seed: crate::batch::game_seed(common.seed, i),
        })
        .collect();
    let still = std::sync::Mutex::new(vec![None; jobs.len()]);
    let index_of: std::collections::HashMap<u64, usize> =
        jobs.iter().enumerate().map(|(k, j)| (j.seed, k)).collect();
    let progress = common.progress(what);
    let games = super::run_games_with(
        std::slice::from_ref(scenario),
        &jobs,
        common.jobs,
        &progress,
        &|s, job| {
            let mut sink = StillnessSink::new(s);
            let g = crate::inproc::simulate(s.clone(), job.seed, &mut sink)?;
            if let (Ok(mut all), Some(&k)) = (still.lock(), index_of.get(&job.seed)) {
                all[k] = sink.result();
            }
            Ok(g)
        },
    )?;
    let still = still
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker panicked"))?;
    Ok(games.into_iter().zip(still).collect())
}

/// Run the study: `runs` games per reading.
pub fn study(runs: u64, common: &Common) -> anyhow::Result<Report> {
    let runs = runs.max(1);
    let mut results = Vec::new();
    for row in ROWS {
        let games = play_with_stillness(&row.scenario()?, runs, common, row.key)?;
        results.push(row_result(row.key, &games));
    }
    Ok(report(&results, runs, common))
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{:.1} %", 100.0 * x))
}

fn report(results: &[RowResult], runs: u64, common: &Common) -> Report {
    let mut md = format!(
        "## Ablation: which reading of the paper decides how long the evader survives\n\n\
         The paper scenario with the paper's zig-zag sweep, {runs} games per row, the same seeds \
         for every row; each row changes the reading named (the first is the `paper` strategies \
         as they are now). Interception time = first detection → capture, over captured games. \
         Speeds are distance / interception time per captured game (pursuers: the mean of the \
         three), median (p10–p90). The paper's eight games: 13.1–25.6 s, its evader at \
         0.392–0.453 m/s (median {PAPER_EVADER_SPEED}), every pursuer's distance below the \
         evader's in all eight rows. \"Paper inside\": the eight times lie inside the row's \
         p10–p90; \"near 0.44\": the median evader speed within ±{SPEED_TOLERANCE} m/s.\n\n"
    );
    let mut rows = Vec::new();
    let mut quotes = Vec::new();
    let mut csv_rows = Vec::new();
    for (row, r) in ROWS.iter().zip(results) {
        let f = &r.figures;
        rows.push(vec![
            format!("`{}`: {}", row.key, row.label),
            median_cell(&f.interception_time_s),
            spread_cell(&f.evader_speed_m_per_s),
            spread_cell(&r.pursuer_speed_m_per_s),
            pct(r.inside_paper_range),
            pct(r.pursuers_below_evader),
            f.rate_cell(),
            format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
            r.still.len().to_string(),
            yes_no(r.paper_inside_p10_p90),
            yes_no(r.evader_near_paper_speed),
        ]);
        quotes.push(format!(
            "- `{}` (pursuers `{}`, evader `{}`{}): \"{}\"",
            row.key,
            row.pursuers,
            row.evader,
            row.epsilon.map_or(String::new(), |e| format!(", ε = {e}")),
            row.quote
        ));
        let mut cells = vec![
            row.key.to_string(),
            row.pursuers.to_string(),
            row.evader.to_string(),
        ];
        cells.extend(f.cells(&columns()));
        cells.extend([
            csv_opt(f.evader_speed_m_per_s.median),
            csv_opt(r.pursuer_speed_m_per_s.median),
            csv_opt(r.inside_paper_range),
            csv_opt(r.pursuers_below_evader),
            r.still.len().to_string(),
            r.paper_inside_p10_p90.to_string(),
            r.evader_near_paper_speed.to_string(),
        ]);
        csv_rows.push(cells);
    }
    md += &md_table(
        &[
            "reading",
            "interception (s), median (p10–p90)",
            "evader m/s",
            "pursuers m/s",
            "in 13.1–25.6 s",
            "pursuers < evader distance",
            "capture rate [95 % CI]",
            "captured / escaped / timeout",
            "still > 2 s",
            "paper inside p10–p90",
            "near 0.44 m/s",
        ],
        &rows,
    );
    md += "\nThe sentences read:\n\n";
    md += &quotes.join("\n");
    md += "\n\n";
    md += &verdict(results);
    md += &still_section(results);
    md += "\n";
    md += &provenance(
        &format!("pegsim study ablation --runs {runs} --seed {}", common.seed),
        common,
    );
    let mut header = vec!["reading", "pursuers", "evader"];
    header.extend(Col::names(&columns()));
    header.extend([
        "evader_speed_median",
        "pursuer_speed_median",
        "inside_paper_range",
        "pursuers_below_evader",
        "still_over_2s",
        "paper_inside_p10_p90",
        "evader_near_paper_speed",
    ]);
    let json = serde_json::json!({
        "study": "ablation",
        "runs": runs,
        "seed": common.seed,
        "rows": results,
    });
    Report {
        name: "ablation".into(),
        markdown: md.clone(),
        files: vec![
            ("ablation.md".into(), md),
            ("ablation.csv".into(), super::csv(&header, &csv_rows)),
            ("ablation-still.csv".into(), still_csv(results)),
        ],
        counterexamples: Vec::new(),
        json,
        batch: None,
    }
}

fn yes_no(b: bool) -> String {
    if b { "yes" } else { "no" }.into()
}

fn spread_cell(s: &Spread) -> String {
    match (s.median, s.p10, s.p90) {
        (Some(m), Some(a), Some(b)) => format!("{m:.2} ({a:.2}–{b:.2})"),
        _ => "–".into(),
    }
}

/// Which rows, if any, put the paper's eight games inside the p10–p90 with the evader near
/// 0.44 m/s.
fn verdict(results: &[RowResult]) -> String {
    let both: Vec<&str> = results
        .iter()
        .filter(|r| r.paper_inside_p10_p90 && r.evader_near_paper_speed)
        .map(|r| r.key)
        .collect();
    let times: Vec<&str> = results
        .iter()
        .filter(|r| r.paper_inside_p10_p90)
        .map(|r| r.key)
        .collect();
    let list = |v: &[&str]| {
        v.iter()
            .map(|k| format!("`{k}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if !both.is_empty() {
        format!(
            "**Verdict.** The paper's eight games lie inside the p10–p90 with the evader near \
             0.44 m/s under: {}.\n\n",
            list(&both)
        )
    } else if !times.is_empty() {
        format!(
            "**Verdict.** No reading reproduces both the times and the evader's speed. The \
             eight times lie inside the p10–p90 under {}, but with the evader slower than the \
             paper's.\n\n",
            list(&times)
        )
    } else {
        "**Verdict.** No reading puts the paper's eight games inside our p10–p90.\n\n".into()
    }
}

/// The games with the evader still for more than 2 s: counted by place and phase for every
/// row, listed game by game for the first (the `paper` strategies as they are now); the full
/// list of every row is `ablation-still.csv`.
fn still_section(results: &[RowResult]) -> String {
    let mut md = String::from(
        "### Games with the evader standing still for more than 2 s\n\n\
         Standing still: the evader's centre within 1 cm of where the stretch began; each \
         game counts once, by its longest stretch (where it was, the phase it began in).\n\n",
    );
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            vec![
                format!("`{}`", r.key),
                r.still.len().to_string(),
                by_place(&r.still),
            ]
        })
        .collect();
    md += &md_table(&["reading", "games", "where (phase)"], &rows);
    if let Some(first) = results.first() {
        md += &format!("\nEvery such game of `{}`:\n\n", first.key);
        if first.still.is_empty() {
            md += "None.\n";
        } else {
            md += &md_table(&STILL_HEADER, &still_rows(&first.still));
        }
    }
    md
}

/// "2 wall (pursuit), 1 corner (capture)": still games counted by place and phase, or "–".
pub(super) fn by_place(still: &[(usize, String, Still)]) -> String {
    let mut by: std::collections::BTreeMap<String, usize> = Default::default();
    for (_, _, s) in still {
        *by.entry(format!("{} ({})", s.place.as_str(), s.phase))
            .or_default() += 1;
    }
    if by.is_empty() {
        return "–".into();
    }
    by.iter()
        .map(|(k, n)| format!("{n} {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The columns of [`still_rows`].
pub(super) const STILL_HEADER: [&str; 7] = [
    "game",
    "still (s)",
    "from (s)",
    "at",
    "where",
    "phase",
    "outcome",
];

/// One table row per still game: game, still (s), from (s), at, where, phase, outcome.
pub(super) fn still_rows(still: &[(usize, String, Still)]) -> Vec<Vec<String>> {
    still
        .iter()
        .map(|(k, outcome, s)| {
            vec![
                k.to_string(),
                format!("{:.2}", s.seconds),
                format!("{:.2}", s.from_s),
                format!("({:.2}, {:.2})", s.at[0], s.at[1]),
                s.place.as_str().into(),
                s.phase.into(),
                outcome.clone(),
            ]
        })
        .collect()
}

/// `ablation-still.csv`: every still game of every row.
fn still_csv(results: &[RowResult]) -> String {
    let mut rows = Vec::new();
    for r in results {
        for row in still_rows(&r.still) {
            let mut cells = vec![r.key.to_string()];
            cells.extend(row);
            rows.push(cells);
        }
    }
    super::csv(
        &[
            "reading", "game", "still_s", "from_s", "at", "where", "phase", "outcome",
        ],
        &rows,
    )
}
