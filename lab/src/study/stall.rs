//! `pegsim study stall`: every game of the paper scenario (paper pursuers, paper evader) in
//! which the evader stands still for more than 2 s ([`crate::stillness`]), counted from the
//! games themselves, per sweep. Issue #13 asks for "0 in 10,000 paper games" of the gate-end
//! stall and an account of every game with such a stretch: `--runs 10000` plays them.
//!
//! Game `i` of a sweep plays `batch::game_seed(seed, i)`, so `pegsim batch --scenario paper
//! --sweep S --runs N --seed SEED` plays exactly these games, and `pegsim sim --sweep S --seed
//! <the row's seed>` replays any row.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{Scenario, SweepKind};
use pegsim_world::GameSummary;

use super::ablation::{by_place, play_with_stillness, still_rows, STILL_HEADER};
use super::{md_table, provenance, Common, Report};
use crate::stillness::{Still, STILL_RADIUS, STILL_S};

/// Games per sweep by default.
pub const DEFAULT_RUNS: u64 = 10_000;

/// One sweep's account.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SweepStalls {
    /// The sweep.
    pub sweep: &'static str,
    /// Games played.
    pub games: u64,
    /// Games per outcome: captured, escaped, timeout.
    pub outcomes: [u64; 3],
    /// Every game (index, outcome, the still stretch) with the evader still over 2 s.
    pub still: Vec<(usize, String, Still)>,
    /// Their game seeds, in the same order.
    pub seeds: Vec<u64>,
}

fn account(sweep: SweepKind, games: &[(GameSummary, Option<Still>)], seed: u64) -> SweepStalls {
    let count = |o: &str| games.iter().filter(|(g, _)| g.outcome == o).count() as u64;
    let still: Vec<(usize, String, Still)> = games
        .iter()
        .enumerate()
        .filter_map(|(k, (g, s))| s.map(|s| (k, g.outcome.clone(), s)))
        .collect();
    SweepStalls {
        sweep: sweep.as_str(),
        games: games.len() as u64,
        outcomes: [count("captured"), count("escaped"), count("timeout")],
        seeds: still
            .iter()
            .map(|(k, _, _)| crate::batch::game_seed(seed, *k as u64))
            .collect(),
        still,
    }
}

/// Run the study: `runs` paper games per sweep of `common.sweeps`.
pub fn study(runs: u64, common: &Common) -> anyhow::Result<Report> {
    let runs = runs.max(1);
    let mut results = Vec::new();
    for &sweep in &common.sweeps {
        let mut scenario = Scenario::paper();
        scenario.set_sweep(sweep);
        let games = play_with_stillness(&scenario, runs, common, sweep.as_str())?;
        results.push(account(sweep, &games, common.seed));
    }
    Ok(report(&results, runs, common))
}

fn report(results: &[SweepStalls], runs: u64, common: &Common) -> Report {
    let sweeps = common
        .sweeps
        .iter()
        .map(|s| s.as_str())
        .collect::<Vec<_>>()
        .join(" ");
    let mut md = format!(
        "## Games with the evader standing still for more than {STILL_S} s\n\n\
         The paper scenario (paper pursuers, paper evader), {runs} games per sweep, the same \
         seeds for each sweep. Standing still: the evader's centre within {} cm of where the \
         stretch began, for more than {STILL_S} s; each game counts once, by its longest \
         stretch (where it was — \"beside the gate\" is the gate-end stall — and the phase it \
         began in).\n\n",
        STILL_RADIUS * 100.0
    );
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            vec![
                r.sweep.to_string(),
                r.games.to_string(),
                format!("{} / {} / {}", r.outcomes[0], r.outcomes[1], r.outcomes[2]),
                r.still.len().to_string(),
                by_place(&r.still),
            ]
        })
        .collect();
    md += &md_table(
        &[
            "sweep",
            "games",
            "captured / escaped / timeout",
            "still > 2 s",
            "where (phase)",
        ],
        &rows,
    );
    let mut csv_rows = Vec::new();
    for r in results {
        md += &format!("\nEvery such game, {} sweep:\n\n", r.sweep);
        let rows = seeded(r);
        if rows.is_empty() {
            md += "None.\n";
        } else {
            let mut header = STILL_HEADER.to_vec();
            header.push("seed");
            md += &md_table(&header, &rows);
        }
        for row in rows {
            let mut cells = vec![r.sweep.to_string()];
            cells.extend(row);
            csv_rows.push(cells);
        }
    }
    md += "\n";
    md += &provenance(
        &format!(
            "pegsim study stall --runs {runs} --seed {} --sweep {}",
            common.seed,
            if common.sweeps.len() > 1 {
                "both"
            } else {
                sweeps.as_str()
            }
        ),
        common,
    );
    let json = serde_json::json!({
        "study": "stall",
        "runs": runs,
        "seed": common.seed,
        "sweeps": results,
    });
    Report {
        name: "stall".into(),
        markdown: md.clone(),
        files: vec![
            ("stall.md".into(), md),
            (
                "stall.csv".into(),
                super::csv(
                    &[
                        "sweep", "game", "still_s", "from_s", "at", "where", "phase", "outcome",
                        "seed",
                    ],
                    &csv_rows,
                ),
            ),
        ],
        counterexamples: Vec::new(),
        json,
        batch: None,
    }
}

/// The still games' rows with their seeds appended.
fn seeded(r: &SweepStalls) -> Vec<Vec<String>> {
    still_rows(&r.still)
        .into_iter()
        .zip(&r.seeds)
        .map(|(mut row, seed)| {
            row.push(seed.to_string());
            row
        })
        .collect()
}
