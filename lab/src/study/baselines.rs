//! `pegsim study baselines`: the paper's strategy placed among baselines. Every pursuer
//! strategy (paper, improved, voronoi, gate-guard, greedy) against every evader (paper,
//! random-walk, gate-aware), on the paper scenario, the same game seeds for every pairing.
//!
//! Strategies that sweep (paper, improved, greedy) are played with each sweep of `--sweep`
//! (both by default: "paper + paper sweep" is the paper-literal strategy); voronoi and
//! gate-guard never sweep, and are played once. Each pairing is "N seeds of one scenario", so
//! `pegsim batch --scenario paper --pursuers P --evader E --sweep S --runs N --seed S0` plays
//! exactly its games.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{EvaderStrategy, PursuerStrategy, Scenario, SweepKind};

use super::svg::{self, Anchor, Axes, Svg};
use super::{md_table, median_cell, provenance, Col, Common, Figures, Report};
use crate::batch::{self, BatchSpec, Shard, BATCH_FORMAT};

/// The figures' columns of `baselines.csv`, after the pairing's own.
fn columns() -> Vec<Col> {
    Col::with_outcomes(&[
        Col::InterceptionMedian,
        Col::InterceptionP10,
        Col::InterceptionP90,
        Col::GameTimeMedian,
        Col::GameTimeP10,
        Col::GameTimeP90,
    ])
}

/// Games per pairing by default.
pub const DEFAULT_RUNS: u64 = 200;

/// The pursuer strategies, in table order.
pub const PURSUERS: [PursuerStrategy; 5] = [
    PursuerStrategy::Paper,
    PursuerStrategy::Improved,
    PursuerStrategy::Voronoi,
    PursuerStrategy::GateGuard,
    PursuerStrategy::Greedy,
];

/// The evader strategies, in table order.
pub const EVADERS: [EvaderStrategy; 3] = [
    EvaderStrategy::Paper,
    EvaderStrategy::RandomWalk,
    EvaderStrategy::GateAware,
];

/// Whether a pursuer strategy ever plays the sweep (else the sweep is not a variable of it).
pub fn sweeps(strategy: PursuerStrategy) -> bool {
    matches!(
        strategy,
        PursuerStrategy::Paper | PursuerStrategy::Improved | PursuerStrategy::Greedy
    )
}

/// One pairing: the pursuers (with their sweep, when they sweep) against an evader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pairing {
    /// Pursuers.
    pub pursuers: PursuerStrategy,
    /// The sweep they play; `None` for strategies that never sweep.
    pub sweep: Option<SweepKind>,
    /// Evader.
    pub evader: EvaderStrategy,
}

impl Pairing {
    /// "paper (paper sweep)", "voronoi".
    pub fn pursuers_label(&self) -> String {
        match self.sweep {
            Some(s) => format!("{} ({} sweep)", self.pursuers, s.as_str()),
            None => self.pursuers.to_string(),
        }
    }

    /// The paper scenario with this pairing's strategies.
    pub fn scenario(&self) -> Scenario {
        let mut s = Scenario::paper();
        s.set_pursuer_strategy(self.pursuers);
        s.set_evader_strategy(self.evader);
        s.set_sweep(self.sweep.unwrap_or_default());
        s
    }
}

/// Every pairing for the sweeps given, in table order (pursuers, sweep, evader).
pub fn pairings(sweep_kinds: &[SweepKind]) -> Vec<Pairing> {
    let mut out = Vec::new();
    for p in PURSUERS {
        let sweep_list: Vec<Option<SweepKind>> = if sweeps(p) {
            sweep_kinds.iter().copied().map(Some).collect()
        } else {
            vec![None]
        };
        for sweep in sweep_list {
            for evader in EVADERS {
                out.push(Pairing {
                    pursuers: p,
                    sweep,
                    evader,
                });
            }
        }
    }
    out
}

/// The result of one pairing.
#[derive(Debug, Clone)]
pub struct PairingResult {
    /// The pairing.
    pub pairing: Pairing,
    /// Its figures.
    pub figures: Figures,
}

/// Run the study: `runs` games per pairing.
pub fn study(runs: u64, common: &Common) -> anyhow::Result<Report> {
    let runs = runs.max(1);
    let mut results = Vec::new();
    for pairing in pairings(&common.sweeps) {
        let scenario = pairing.scenario();
        let spec = BatchSpec {
            format: BATCH_FORMAT,
            scenario_toml: scenario.to_toml(),
            scenario: scenario.name.clone(),
            seed: common.seed,
            runs,
            sweeps: vec![scenario.sweep],
            shard: Shard::WHOLE,
        };
        let label = format!("{} vs {}", pairing.pursuers_label(), pairing.evader);
        let progress = common.progress(&label);
        let rows = batch::run(&spec, &scenario, common.jobs, &progress, None)?;
        results.push(PairingResult {
            pairing,
            figures: Figures::of(rows.iter().map(|r| &r.summary)),
        });
    }
    Ok(report(&results, runs, common))
}

fn report(results: &[PairingResult], runs: u64, common: &Common) -> Report {
    let mut md = format!(
        "## Baselines: every pursuer strategy against every evader\n\n\
         The paper scenario, {runs} games per pairing, the same seeds for every pairing. Capture \
         rate with its Wilson 95 % interval; interception time (first detection → capture) and \
         game time (start → capture) as median (p10–p90) over captured games. \"paper (paper \
         sweep)\" is the paper-literal strategy; voronoi pursuers are omniscient (the world \
         grants them every pose and the room) and never sweep, gate-guard pursuers never \
         leave the gate's neighbourhood; the gate-aware evader is told where the gate is. The paper's \
         sufficient condition concerns the paper's pursuers against the paper's evader; it is \
         tested by `pegsim study table1`, not here.\n\n"
    );
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for r in results {
        let f = &r.figures;
        let p = &r.pairing;
        rows.push(vec![
            p.pursuers_label(),
            p.evader.to_string(),
            f.runs.to_string(),
            format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
            f.rate_cell(),
            median_cell(&f.interception_time_s),
            median_cell(&f.game_time_s),
        ]);
        let mut cells = vec![
            p.pursuers.to_string(),
            p.sweep.map_or(String::new(), |s| s.as_str().to_string()),
            p.evader.to_string(),
        ];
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
            "game time (s), median (p10–p90)",
        ],
        &rows,
    );
    md += "\nFigure: `baselines.svg`.\n\n";
    md += &provenance(
        &format!(
            "pegsim study baselines --runs {runs} --seed {} --sweep {}",
            common.seed,
            super::map::sweep_flag(&common.sweeps)
        ),
        common,
    );
    let mut header = vec!["pursuers", "sweep", "evader"];
    header.extend(Col::names(&columns()));
    let csv = super::csv(&header, &csv_rows);
    let files = vec![
        ("baselines.md".to_string(), md.clone()),
        ("baselines.csv".to_string(), csv),
        ("baselines.svg".to_string(), plot(results)),
    ];
    let json = serde_json::json!({
        "study": "baselines",
        "runs": runs,
        "seed": common.seed,
        "pairings": results.iter().map(|r| serde_json::json!({
            "pursuers": r.pairing.pursuers.as_str(),
            "sweep": r.pairing.sweep.map(|s| s.as_str()),
            "evader": r.pairing.evader.as_str(),
            "figures": serde_json::to_value(&r.figures).unwrap_or_default(),
        })).collect::<Vec<_>>(),
    });
    Report {
        name: "baselines".into(),
        markdown: md,
        files,
        counterexamples: Vec::new(),
        json,
        batch: None,
    }
}

/// Two panels over the pursuer strategies (one column each, the sweep in the label): capture
/// rate with its Wilson interval, and median interception time with p10–p90, one colour per
/// evader.
pub fn plot(results: &[PairingResult]) -> String {
    let names: Vec<&str> = EVADERS.iter().map(|e| e.as_str()).collect();
    plot_with(
        results,
        &names,
        &|e| EVADERS.iter().position(|&x| x == e).unwrap_or(0),
        "Paper scenario: pursuer strategies against evader strategies",
    )
}

/// [`plot`] with its own legend: `slot` gives an evader's colour (its index in `legend`).
pub fn plot_with(
    results: &[PairingResult],
    legend: &[&str],
    slot: &dyn Fn(EvaderStrategy) -> usize,
    title: &str,
) -> String {
    let mut columns: Vec<String> = Vec::new();
    for r in results {
        let label = r.pairing.pursuers_label();
        if !columns.contains(&label) {
            columns.push(label);
        }
    }
    let (width, panel_h, left, top, gap) = (820.0, 230.0, 80.0, 60.0, 110.0);
    let height = top + 2.0 * (panel_h + gap);
    let mut doc = Svg::new(width, height);
    doc.text([width / 2.0, 22.0], 15.0, Anchor::Middle, title);
    let entries: Vec<(&str, &str)> = legend
        .iter()
        .enumerate()
        .map(|(k, e)| (svg::PALETTE[k % svg::PALETTE.len()], *e))
        .collect();
    svg::legend(&mut doc, [left, 42.0], &entries);
    let time_hi = results
        .iter()
        .filter_map(|r| r.figures.interception_time_s.p90)
        .fold(1.0_f64, f64::max)
        * 1.1;
    let n = columns.len().max(1) as f64;
    let panels: [(&str, &str, [f64; 2]); 2] = [
        (
            "capture rate (%), Wilson 95 % interval",
            "capture rate (%)",
            [0.0, 101.0],
        ),
        (
            "interception time (s), median with p10–p90 (captured games)",
            "interception time (s)",
            [0.0, time_hi],
        ),
    ];
    for (k, (title, y_label, y_range)) in panels.iter().enumerate() {
        let axes = Axes {
            area: [
                left,
                top + k as f64 * (panel_h + gap) + 12.0,
                width - left - 30.0,
                panel_h,
            ],
            x: [0.0, n],
            y: *y_range,
        };
        axes.draw(
            &mut doc,
            &[],
            &svg::nice_ticks(y_range[0], y_range[1], 5),
            "",
            y_label,
        );
        doc.text(
            [axes.area[0], axes.area[1] - 5.0],
            12.0,
            Anchor::Start,
            title,
        );
        for (c, label) in columns.iter().enumerate() {
            let x = axes.px(c as f64 + 0.5);
            let y = axes.area[1] + axes.area[3] + 16.0;
            // Long labels on two lines: the strategy, then its sweep.
            let (first, second) = label.split_once(" (").unwrap_or((label.as_str(), ""));
            doc.text([x, y], 11.0, Anchor::Middle, first);
            if !second.is_empty() {
                doc.text([x, y + 13.0], 10.0, Anchor::Middle, &format!("({second}"));
            }
        }
        for r in results {
            let Some(c) = columns
                .iter()
                .position(|l| *l == r.pairing.pursuers_label())
            else {
                continue;
            };
            let e = slot(r.pairing.evader);
            let colour = svg::PALETTE[e % svg::PALETTE.len()];
            let centre = (legend.len().max(1) - 1) as f64 / 2.0;
            let x = axes.px(c as f64 + 0.5 + (e as f64 - centre) * 0.18);
            let f = &r.figures;
            let point = if k == 0 {
                match (f.capture_rate, f.capture_rate_ci95) {
                    (Some(v), Some([a, b])) => Some([100.0 * v, 100.0 * a, 100.0 * b]),
                    _ => None,
                }
            } else {
                let s = &f.interception_time_s;
                match (s.median, s.p10, s.p90) {
                    (Some(m), Some(a), Some(b)) => Some([m, a, b]),
                    _ => None,
                }
            };
            let Some([v, lo, hi]) = point else {
                continue;
            };
            if lo < hi {
                let (ylo, yhi) = (axes.py(lo), axes.py(hi));
                doc.line([x, ylo], [x, yhi], colour, 1.4, "");
                doc.line([x - 4.0, ylo], [x + 4.0, ylo], colour, 1.4, "");
                doc.line([x - 4.0, yhi], [x + 4.0, yhi], colour, 1.4, "");
            }
            doc.circle([x, axes.py(v)], 4.0, colour, Some("#ffffff"));
        }
    }
    doc.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairings_cover_every_strategy_and_play_sweeps_only_where_they_matter() {
        let all = pairings(&[SweepKind::Default, SweepKind::Paper]);
        // paper, improved, greedy × 2 sweeps, voronoi and gate-guard once: 8 × 3 evaders.
        assert_eq!(all.len(), 8 * 3);
        for p in PURSUERS {
            for e in EVADERS {
                assert!(all.iter().any(|x| x.pursuers == p && x.evader == e));
            }
        }
        assert!(all
            .iter()
            .filter(|x| !sweeps(x.pursuers))
            .all(|x| x.sweep.is_none()));
        let literal = Pairing {
            pursuers: PursuerStrategy::Paper,
            sweep: Some(SweepKind::Paper),
            evader: EvaderStrategy::Paper,
        };
        assert!(all.contains(&literal));
        let s = literal.scenario();
        assert_eq!(s.sweep, SweepKind::Paper);
        assert_eq!(s.source.pursuers.sweep, SweepKind::Paper);
    }
}
