//! `pegsim study adversary`: the strongest evader against each pursuer strategy.
//!
//! The evaders are [`pegsim_evader::adversary`]'s family: rule-abiding (the paper evader's
//! speed, sensing and observation, plus the gate's position as the gate-aware baseline has
//! it), nine weights. `--search` runs CMA-ES (the `cmaes` crate) for each target on
//! *training* seeds (`batch::game_seed(train_seed, i)`), maximising the share of games not
//! captured (escape or timeout) with the mean game time as a small tie-break, and writes each
//! best as `adversaries/adversary-<target>.toml` under `--out`; copied into
//! `services/evader/adversaries/`, it becomes the named strategy `--evader adversary-<target>`.
//!
//! Without `--search` the study plays the named adversaries as they are compiled in, on
//! *held-out* seeds (`batch::game_seed(seed, i)`, never used in training), each target against
//! the gate-aware baseline and against its own adversary: capture rate with its Wilson
//! interval, interception time, an SVG, and every counterexample to the sufficient condition
//! as a replayable scenario file.

use cmaes::{CMAESOptions, DVector};
use pegsim_evader::adversary::{AdversaryFile, Params, BOUNDS};
use pegsim_interfaces::scenario::{EvaderStrategy, PursuerStrategy, Scenario, SweepKind};
use pegsim_world::GameSummary;

use super::baselines::{self, Pairing, PairingResult};
use super::{counter, md_table, median_cell, provenance, Col, Common, Figures, Job, Report};

/// The figures' columns of `adversary.csv`, after the pairing's own.
fn columns() -> Vec<Col> {
    Col::with_outcomes(&[
        Col::InterceptionMedian,
        Col::InterceptionP10,
        Col::InterceptionP90,
        Col::Held,
        Col::HeldEscaped,
    ])
}

/// Held-out games per pairing by default.
pub const DEFAULT_RUNS: u64 = 1000;

/// The base seed of the training games by default (the held-out ones use `--seed`).
pub const DEFAULT_TRAIN_SEED: u64 = 1001;

/// A pursuer strategy an adversary is searched against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// The paper-literal pursuers (`paper`, paper sweep).
    Paper,
    /// `paper` with the default (lanes) sweep.
    Default,
    /// `improved` with the paper sweep.
    Improved,
    /// Omniscient Voronoi pursuit.
    Voronoi,
}

impl Target {
    /// Every target, in table order.
    pub const ALL: [Target; 4] = [
        Target::Paper,
        Target::Default,
        Target::Improved,
        Target::Voronoi,
    ];

    /// Its name (the adversary is `adversary-<name>`).
    pub fn as_str(self) -> &'static str {
        match self {
            Target::Paper => "paper",
            Target::Default => "default",
            Target::Improved => "improved",
            Target::Voronoi => "voronoi",
        }
    }

    /// The named adversary found against it.
    pub fn adversary(self) -> EvaderStrategy {
        match self {
            Target::Paper => EvaderStrategy::AdversaryPaper,
            Target::Default => EvaderStrategy::AdversaryDefault,
            Target::Improved => EvaderStrategy::AdversaryImproved,
            Target::Voronoi => EvaderStrategy::AdversaryVoronoi,
        }
    }

    /// The pairing of these pursuers with `evader`.
    pub fn pairing(self, evader: EvaderStrategy) -> Pairing {
        let (pursuers, sweep) = match self {
            Target::Paper => (PursuerStrategy::Paper, Some(SweepKind::Paper)),
            Target::Default => (PursuerStrategy::Paper, Some(SweepKind::Default)),
            Target::Improved => (PursuerStrategy::Improved, Some(SweepKind::Paper)),
            Target::Voronoi => (PursuerStrategy::Voronoi, None),
        };
        Pairing {
            pursuers,
            sweep,
            evader,
        }
    }
}

/// How the search runs.
#[derive(Debug, Clone)]
pub struct SearchConfig {
    /// Targets to search against.
    pub targets: Vec<Target>,
    /// CMA-ES generations.
    pub generations: usize,
    /// CMA-ES population (candidates per generation).
    pub population: usize,
    /// Training games per candidate.
    pub train_runs: u64,
    /// Base seed of the training games.
    pub train_seed: u64,
}

/// A candidate's parameters from CMA-ES's coordinates: each in [0, 1] over its bounds.
pub fn params_of(x: &[f64]) -> Params {
    let mut v = [0.0; 9];
    for (i, (_, lo, hi)) in BOUNDS.iter().enumerate() {
        v[i] = lo + (hi - lo) * x.get(i).copied().unwrap_or(0.5).clamp(0.0, 1.0);
    }
    Params::from_vec(&v)
}

/// CMA-ES's coordinates of a parameter set.
pub fn coordinates_of(p: &Params) -> Vec<f64> {
    p.to_vec()
        .iter()
        .zip(BOUNDS)
        .map(|(v, (_, lo, hi))| (v - lo) / (hi - lo))
        .collect()
}

/// Play `runs` games of `scenario` with the candidate evader `params`.
fn play_candidate(
    scenario: &Scenario,
    params: Params,
    seeds: &[u64],
    jobs: usize,
) -> anyhow::Result<Vec<GameSummary>> {
    let list: Vec<Job> = seeds
        .iter()
        .map(|&seed| Job { scenario: 0, seed })
        .collect();
    super::run_games_with(
        std::slice::from_ref(scenario),
        &list,
        jobs,
        &|_, _| {},
        &|s, job| crate::inproc::simulate_adversary(s.clone(), job.seed, params),
    )
}

/// The objective to minimise: minus the share of games not captured, minus a tenth of the mean
/// game time as a share of the timeout (so that, among candidates that never escape, the one
/// that survives longer ranks first).
pub fn objective(games: &[GameSummary], timeout: f64) -> f64 {
    if games.is_empty() {
        return 0.0;
    }
    let n = games.len() as f64;
    let lost = games.iter().filter(|g| g.outcome != "captured").count() as f64;
    let time = games
        .iter()
        .map(|g| g.game_time_s.min(timeout))
        .sum::<f64>()
        / n;
    -(lost / n) - 0.1 * time / timeout
}

/// The result of one search.
#[derive(Debug, Clone)]
pub struct Found {
    /// Against whom.
    pub target: Target,
    /// The file to save.
    pub file: AdversaryFile,
    /// Objective of the start and of the best.
    pub start_objective: f64,
    /// The best's objective.
    pub best_objective: f64,
    /// Games played.
    pub games: usize,
}

/// Search the strongest adversary against `target`.
pub fn search(target: Target, config: &SearchConfig, common: &Common) -> anyhow::Result<Found> {
    let scenario = target.pairing(target.adversary()).scenario();
    let seeds: Vec<u64> = (0..config.train_runs)
        .map(|i| crate::batch::game_seed(config.train_seed, i))
        .collect();
    let timeout = scenario.timeout;
    let played = std::cell::Cell::new(0usize);
    let failure: std::cell::RefCell<Option<anyhow::Error>> = Default::default();
    let evaluate = |x: &DVector<f64>| -> f64 {
        let params = params_of(x.as_slice());
        match play_candidate(&scenario, params, &seeds, common.jobs) {
            Ok(games) => {
                played.set(played.get() + games.len());
                objective(&games, timeout)
            }
            Err(e) => {
                failure.borrow_mut().get_or_insert(e);
                0.0
            }
        }
    };
    let start = coordinates_of(&Params::START);
    let start_objective = evaluate(&DVector::from_vec(start.clone()));
    let mut cma = CMAESOptions::new(start, 0.25)
        .population_size(config.population.max(4))
        .max_generations(config.generations.max(1))
        .seed(config.train_seed ^ target as u64)
        .build(&evaluate)
        .map_err(|e| anyhow::anyhow!("CMA-ES options refused: {e:?}"))?;
    let mut generation = 0;
    while cma.next().is_none() {
        generation += 1;
        if common.progress {
            let best = cma.overall_best_individual().map_or(f64::NAN, |b| b.value);
            eprintln!(
                "  adversary-{}: generation {generation}, best objective {best:.4}",
                target.as_str()
            );
        }
    }
    if let Some(e) = failure.take() {
        return Err(e);
    }
    let (best, best_objective) = match cma.overall_best_individual() {
        Some(b) if b.value < start_objective => (params_of(b.point.as_slice()), b.value),
        _ => (Params::START, start_objective),
    };
    // The training escape rate of the best, for the record: replayed once.
    let games = play_candidate(&scenario, best, &seeds, common.jobs)?;
    let lost = games.iter().filter(|g| g.outcome != "captured").count();
    Ok(Found {
        target,
        file: AdversaryFile {
            name: target.adversary().as_str().to_string(),
            against: target.pairing(target.adversary()).pursuers_label(),
            found_by: format!(
                "pegsim study adversary --search --against {} --generations {} --population {} \
                 --train-runs {} --train-seed {}",
                target.as_str(),
                config.generations,
                config.population,
                config.train_runs,
                config.train_seed
            ),
            training_escape_rate: lost as f64 / games.len().max(1) as f64,
            params: best,
        },
        start_objective,
        best_objective,
        games: played.get() + games.len(),
    })
}

/// Run the search for every target and report what was found (the files to commit).
pub fn search_study(config: &SearchConfig, common: &Common) -> anyhow::Result<Report> {
    let mut found = Vec::new();
    for &t in &config.targets {
        found.push(search(t, config, common)?);
    }
    let mut md = String::from("## Adversary search (CMA-ES, training seeds)\n\n");
    let mut rows = Vec::new();
    let mut files = Vec::new();
    for f in &found {
        rows.push(vec![
            f.file.name.clone(),
            f.file.against.clone(),
            format!("{:.4}", f.start_objective),
            format!("{:.4}", f.best_objective),
            format!("{:.1} %", 100.0 * f.file.training_escape_rate),
            f.games.to_string(),
        ]);
        let text = format!(
            "# The strongest evader found against `{}` by CMA-ES on training seeds.\n{}",
            f.file.against,
            toml::to_string(&f.file)?
        );
        files.push((format!("adversaries/{}.toml", f.file.name), text));
    }
    md += &md_table(
        &[
            "adversary",
            "against",
            "objective at the start (gate-aware weights)",
            "best objective",
            "training games not captured",
            "games played",
        ],
        &rows,
    );
    md += "\nCopy `adversaries/*.toml` into `services/evader/adversaries/` to make them the named \
           strategies; `pegsim study adversary` then plays them on held-out seeds.\n\n";
    md += &provenance(
        &format!(
            "pegsim study adversary --search --generations {} --population {} --train-runs {} --train-seed {}",
            config.generations, config.population, config.train_runs, config.train_seed
        ),
        common,
    );
    files.push(("adversary-search.md".into(), md.clone()));
    Ok(Report {
        name: "adversary-search".into(),
        markdown: md,
        files,
        counterexamples: Vec::new(),
        json: serde_json::json!({
            "study": "adversary-search",
            "found": found.iter().map(|f| serde_json::json!({
                "name": f.file.name,
                "against": f.file.against,
                "start_objective": f.start_objective,
                "best_objective": f.best_objective,
                "training_not_captured": f.file.training_escape_rate,
                "params": f.file.params,
            })).collect::<Vec<_>>(),
        }),
        batch: None,
    })
}

/// The evaders each target meets on held-out seeds, in table order.
pub fn evaders(target: Target) -> [EvaderStrategy; 2] {
    [EvaderStrategy::GateAware, target.adversary()]
}

/// Play the named adversaries on held-out seeds.
pub fn study(runs: u64, targets: &[Target], common: &Common) -> anyhow::Result<Report> {
    let runs = runs.max(1);
    let mut results = Vec::new();
    let mut found = Vec::new();
    for &t in targets {
        for evader in evaders(t) {
            let pairing = t.pairing(evader);
            let scenario = pairing.scenario();
            let seeds: Vec<Job> = (0..runs)
                .map(|i| Job {
                    scenario: 0,
                    seed: crate::batch::game_seed(common.seed, i),
                })
                .collect();
            let label = format!("{} vs {}", pairing.pursuers_label(), evader);
            let progress = common.progress(&label);
            let games = super::run_games(
                std::slice::from_ref(&scenario),
                &seeds,
                common.jobs,
                &progress,
            )?;
            found.extend(counter::collect(
                "adversary",
                &format!("{}-vs-{}", t.as_str(), evader),
                &scenario,
                &games,
            )?);
            results.push(PairingResult {
                pairing,
                figures: Figures::of(&games),
            });
        }
    }
    Ok(report(&results, &found, runs, common))
}

fn report(
    results: &[PairingResult],
    found: &[counter::Counterexample],
    runs: u64,
    common: &Common,
) -> Report {
    let mut md = format!(
        "## The strongest evader against each pursuer strategy\n\n\
         The paper scenario, {runs} held-out games per pairing (seeds never used in the search). \
         Each target meets the gate-aware baseline and the adversary found against it by \
         `pegsim study adversary --search` (parameters in `services/evader/adversaries/`). \
         Capture rate with its Wilson 95 % interval; interception time (first detection → \
         capture) over captured games.\n\n"
    );
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for r in results {
        let f = &r.figures;
        rows.push(vec![
            r.pairing.pursuers_label(),
            r.pairing.evader.to_string(),
            f.runs.to_string(),
            format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
            f.rate_cell(),
            median_cell(&f.interception_time_s),
            format!("{} ({} held & escaped)", f.held, f.held_escaped),
        ]);
        let mut cells = vec![r.pairing.pursuers_label(), r.pairing.evader.to_string()];
        cells.extend(f.cells(&columns()));
        csv_rows.push(cells);
    }
    md += &md_table(
        &[
            "pursuers",
            "evader",
            "games",
            "captured / escaped / timeout",
            "capture rate [95 % CI]",
            "interception (s), median (p10–p90)",
            "sufficient condition held",
        ],
        &rows,
    );
    md += &format!(
        "\nCounterexamples (the condition held at detection, the evader escaped): {}{}\n\nFigure: `adversary.svg`.\n\n",
        found.len(),
        if found.is_empty() {
            String::new()
        } else {
            // Listed by pairing; the files themselves are under the directory.
            let mut by: std::collections::BTreeMap<&str, usize> = Default::default();
            for c in found {
                *by.entry(c.label.as_str()).or_default() += 1;
            }
            format!(
                ", saved under `{}/` as `adversary-<pairing>-<sweep>-seed<N>.toml` ({})",
                counter::DIR,
                by.iter()
                    .map(|(k, n)| format!("{k}: {n}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    md += &provenance(
        &format!(
            "pegsim study adversary --runs {runs} --seed {}",
            common.seed
        ),
        common,
    );
    let mut header = vec!["pursuers", "evader"];
    header.extend(Col::names(&columns()));
    let mut files = vec![
        ("adversary.md".to_string(), md.clone()),
        ("adversary.csv".to_string(), super::csv(&header, &csv_rows)),
        (
            "adversary.svg".to_string(),
            baselines::plot_with(
                results,
                &["gate-aware", "adversary-<target> (its strongest evader)"],
                &|e| usize::from(e != EvaderStrategy::GateAware),
                "Paper scenario: each pursuer strategy against the gate-aware evader and its strongest evader",
            ),
        ),
    ];
    for c in found {
        files.push((c.path(), c.toml.clone()));
    }
    Report {
        name: "adversary".into(),
        markdown: md,
        files,
        counterexamples: found.to_vec(),
        json: serde_json::json!({
            "study": "adversary",
            "runs": runs,
            "seed": common.seed,
            "pairings": results.iter().map(|r| serde_json::json!({
                "pursuers": r.pairing.pursuers_label(),
                "evader": r.pairing.evader.as_str(),
                "figures": serde_json::to_value(&r.figures).unwrap_or_default(),
            })).collect::<Vec<_>>(),
        }),
        batch: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_round_trip_through_the_bounds() {
        let p = Params::START;
        let again = params_of(&coordinates_of(&p));
        for (a, b) in p.to_vec().iter().zip(again.to_vec()) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        // Coordinates outside [0, 1] land on the bounds.
        let lo = params_of(&[-5.0; 9]).to_vec();
        let hi = params_of(&[5.0; 9]).to_vec();
        for (i, (_, l, h)) in BOUNDS.iter().enumerate() {
            assert_eq!(lo[i], *l);
            assert_eq!(hi[i], *h);
        }
    }

    #[test]
    fn objective_prefers_escapes_then_longer_games() {
        let mut g = crate::simulate(
            <Scenario as pegsim_geometry::LoadScenario>::paper(),
            3,
            &mut (),
        )
        .expect("plays");
        g.outcome = "captured".into();
        g.game_time_s = 10.0;
        let caught_fast = objective(std::slice::from_ref(&g), 120.0);
        g.game_time_s = 60.0;
        let caught_slow = objective(std::slice::from_ref(&g), 120.0);
        g.outcome = "escaped".into();
        g.game_time_s = 10.0;
        let escaped = objective(std::slice::from_ref(&g), 120.0);
        assert!(escaped < caught_slow && caught_slow < caught_fast);
    }
}
