//! `pegsim study params`: capture rate and median interception time against one parameter at a
//! time, the rest as in the paper scenario:
//! - sensing range D in 0.5..=1.5 m (step 0.25);
//! - gate width from 0.5 m to 6D (the gate stays at the corner O1 = (0, 0); widths whose pursuer
//!   starts would stand closer than r to the side wall are refused by the scenario validator,
//!   and reported, not played);
//! - room size: the paper room scaled by 0.6..=1.6 (the gate stays 1 m at the corner).
//!
//! Each value is "N seeds of one scenario": it runs [`crate::batch::run`] with the study's seed,
//! so every value plays the same game seeds.

use clap::ValueEnum;
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{Scenario, ScenarioError};
use pegsim_world::GameSummary;

use super::svg::{self, Panel, Series};
use super::{counter, md_table, median_cell, provenance, Col, Common, Figures, Report};
use crate::batch::{self, BatchSpec, Shard, BATCH_FORMAT};

/// Games per value by default.
pub const DEFAULT_RUNS: u64 = 100;

/// Which parameter(s) to vary (the command-line choice).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// All three.
    All,
    /// Sensing range D.
    Sensing,
    /// Gate width.
    Gate,
    /// Room size.
    Size,
}

/// A parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// Sensing range D (m).
    Sensing,
    /// Gate width (m), gate at the corner O1 = (0, 0).
    Gate,
    /// Room scale factor (the paper room × s; the gate stays 1 m).
    Size,
}

impl Param {
    /// Short name, used in file names and labels.
    pub fn name(self) -> &'static str {
        match self {
            Param::Sensing => "sensing",
            Param::Gate => "gate",
            Param::Size => "size",
        }
    }

    /// Axis label.
    pub fn axis(self) -> &'static str {
        match self {
            Param::Sensing => "sensing range D (m)",
            Param::Gate => "gate width (m), gate at the corner",
            Param::Size => "room scale s (paper room × s; gate 1 m)",
        }
    }

    /// The default values.
    pub fn defaults(self) -> Vec<f64> {
        match self {
            Param::Sensing => vec![0.5, 0.75, 1.0, 1.25, 1.5],
            Param::Gate => vec![0.5, 0.75, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            Param::Size => vec![0.6, 0.8, 1.0, 1.2, 1.4, 1.6],
        }
    }

    /// The paper scenario with this parameter set to `v`, validated.
    pub fn variant(self, base: &Scenario, v: f64) -> Result<Scenario, ScenarioError> {
        let mut file = base.source.clone();
        match self {
            Param::Sensing => file.robots.sensing_range = v,
            Param::Gate => {
                let [o1, o2] = base.gate;
                let len = pegsim_math::hypot(o2[0] - o1[0], o2[1] - o1[1]);
                let axis = [(o2[0] - o1[0]) / len, (o2[1] - o1[1]) / len];
                file.environment.gate = [o1, [o1[0] + axis[0] * v, o1[1] + axis[1] * v]];
            }
            Param::Size => {
                for p in &mut file.environment.vertices {
                    *p = [p[0] * v, p[1] * v];
                }
            }
        }
        file.name = Some(format!("{}-{}{}", base.name, self.name(), v));
        Scenario::from_file(file)
    }
}

/// The figures' columns of `params.csv`, after the parameter's own.
const PARAMS_COLUMNS: [Col; 14] = [
    Col::Games,
    Col::Captured,
    Col::Escaped,
    Col::Timeout,
    Col::EscapedUnseen,
    Col::CaptureRate,
    Col::Ci95Lo,
    Col::Ci95Hi,
    Col::InterceptionMedian,
    Col::InterceptionP10,
    Col::InterceptionP90,
    Col::GameTimeMedian,
    Col::Held,
    Col::HeldEscaped,
];

/// What the study varies.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsConfig {
    /// Games per value and sweep.
    pub runs: u64,
    /// Each parameter with its values.
    pub sets: Vec<(Param, Vec<f64>)>,
}

impl ParamsConfig {
    /// The default values of the chosen parameter(s).
    pub fn defaults(which: Which, runs: u64) -> ParamsConfig {
        let params = match which {
            Which::All => vec![Param::Sensing, Param::Gate, Param::Size],
            Which::Sensing => vec![Param::Sensing],
            Which::Gate => vec![Param::Gate],
            Which::Size => vec![Param::Size],
        };
        ParamsConfig {
            runs,
            sets: params.into_iter().map(|p| (p, p.defaults())).collect(),
        }
    }
}

/// The result of one value.
#[derive(Debug, Clone)]
pub struct ValueResult {
    /// The value.
    pub value: f64,
    /// Room area (m²).
    pub area: f64,
    /// Per sweep: its figures.
    pub by_sweep: Vec<(String, Figures)>,
}

fn area(vertices: &[[f64; 2]]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
        / 2.0
}

/// Run the study.
pub fn study(cfg: &ParamsConfig, common: &Common) -> anyhow::Result<Report> {
    let base = Scenario::paper();
    let runs = cfg.runs.max(1);
    let mut md = format!(
        "## Capture rate and interception time against the parameters\n\n\
         The paper scenario with one parameter changed at a time; {runs} games per value and sweep, \
         the same seeds for every value. Capture rate with its Wilson 95 % interval; interception \
         time (first detection → capture) as median (p10–p90) over captured games.\n\n"
    );
    let mut csv_rows = Vec::new();
    let mut files = Vec::new();
    let mut counterexamples = Vec::new();
    let mut all_games: Vec<GameSummary> = Vec::new();
    let mut json_sets = serde_json::Map::new();
    for (param, values) in &cfg.sets {
        let mut results: Vec<ValueResult> = Vec::new();
        let mut refused: Vec<(f64, String)> = Vec::new();
        for &v in values {
            let scenario = match param.variant(&base, v) {
                Ok(s) => s,
                Err(e) => {
                    refused.push((v, e.to_string()));
                    continue;
                }
            };
            let spec = BatchSpec {
                format: BATCH_FORMAT,
                scenario_toml: scenario.to_toml(),
                scenario: scenario.name.clone(),
                seed: common.seed,
                runs,
                sweeps: common.sweeps.clone(),
                shard: Shard::WHOLE,
            };
            let label = format!("{} = {v}", param.name());
            let progress = common.progress(&label);
            let rows = batch::run(&spec, &scenario, common.jobs, &progress, None)?;
            let mut by_sweep = Vec::new();
            for sweep in &common.sweeps {
                let games: Vec<&GameSummary> = rows
                    .iter()
                    .map(|r| &r.summary)
                    .filter(|g| g.sweep == sweep.as_str())
                    .collect();
                by_sweep.push((
                    sweep.as_str().to_string(),
                    Figures::of(games.iter().copied()),
                ));
            }
            counterexamples.extend(counter::collect(
                "params",
                &format!("{}{v}", param.name()),
                &scenario,
                rows.iter().map(|r| &r.summary),
            )?);
            all_games.extend(rows.into_iter().map(|r| r.summary));
            results.push(ValueResult {
                value: v,
                area: area(&scenario.vertices),
                by_sweep,
            });
        }

        // Table.
        let mut rows = Vec::new();
        for r in &results {
            for (sweep, f) in &r.by_sweep {
                let row = vec![
                    format!("{}", r.value),
                    sweep.clone(),
                    f.runs.to_string(),
                    format!("{} / {} / {}", f.captured, f.escaped, f.timeout),
                    f.escaped_unseen.to_string(),
                    f.rate_cell(),
                    median_cell(&f.interception_time_s),
                    super::fmt_opt(f.game_time_s.median, 1),
                    format!("{} ({} captured)", f.held, f.held_captured),
                    f.held_escaped.to_string(),
                ];
                let mut cells = vec![
                    param.name().to_string(),
                    format!("{}", r.value),
                    format!("{:.3}", r.area),
                    sweep.clone(),
                ];
                cells.extend(f.cells(&PARAMS_COLUMNS));
                csv_rows.push(cells);
                rows.push(row);
            }
        }
        md += &format!("### {}\n\n", param.axis());
        if *param == Param::Size {
            md += &format!(
                "Room areas: {}.\n\n",
                results
                    .iter()
                    .map(|r| format!("s = {} → {:.1} m²", r.value, r.area))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        md += &md_table(
            &[
                "value",
                "sweep",
                "games",
                "captured / escaped / timeout",
                "escaped unseen",
                "capture rate [95 % CI]",
                "interception (s), median (p10–p90)",
                "game time (s), median",
                "suff. held (captured)",
                "held & escaped",
            ],
            &rows,
        );
        if refused.is_empty() {
            md += "\nNo value was refused by the scenario validator.\n";
        } else {
            md += "\nRefused by the scenario validator (not played):\n\n";
            for (v, why) in &refused {
                md += &format!("- {} = {v}: {why}\n", param.name());
            }
        }
        let svg_name = format!("params-{}.svg", param.name());
        md += &format!("\nFigure: `{svg_name}`.\n\n");
        files.push((svg_name, plot(*param, &results, &common.sweeps, &refused)));
        json_sets.insert(
            param.name().to_string(),
            serde_json::json!({
                "values": results.iter().map(|r| serde_json::json!({
                    "value": r.value,
                    "area_m2": r.area,
                    "by_sweep": r.by_sweep.iter().map(|(s, f)| (s.clone(), serde_json::to_value(f).unwrap_or_default())).collect::<serde_json::Map<_, _>>(),
                })).collect::<Vec<_>>(),
                "refused": refused.iter().map(|(v, why)| serde_json::json!({"value": v, "reason": why})).collect::<Vec<_>>(),
            }),
        );
    }
    md += &counter::section(&counterexamples, &Figures::of(&all_games), "params");
    md += "\n";
    let which = match cfg.sets.as_slice() {
        [(p, _)] => p.name(),
        _ => "all",
    };
    md += &provenance(
        &format!(
            "pegsim study params --which {which} --runs {runs} --seed {} --sweep {}",
            common.seed,
            super::map::sweep_flag(&common.sweeps)
        ),
        common,
    );
    let csv = super::csv(
        &["param", "value", "area_m2", "sweep"]
            .into_iter()
            .chain(Col::names(&PARAMS_COLUMNS))
            .collect::<Vec<_>>(),
        &csv_rows,
    );
    files.insert(0, ("params.md".into(), md.clone()));
    files.insert(1, ("params.csv".into(), csv));
    for c in &counterexamples {
        files.push((c.path(), c.toml.clone()));
    }
    let json = serde_json::json!({
        "study": "params",
        "runs": runs,
        "seed": common.seed,
        "params": json_sets,
        "counterexamples": counterexamples.iter().map(|c| c.path()).collect::<Vec<_>>(),
    });
    Ok(Report {
        name: "params".into(),
        markdown: md,
        files,
        counterexamples,
        json,
        batch: None,
    })
}

/// The line plot of one parameter: capture rate (Wilson CI bars) and median interception time
/// (p10–p90 bars) against the value, one line per sweep.
pub fn plot(
    param: Param,
    results: &[ValueResult],
    sweeps: &[pegsim_interfaces::scenario::SweepKind],
    refused: &[(f64, String)],
) -> String {
    let values: Vec<f64> = results
        .iter()
        .map(|r| r.value)
        .chain(refused.iter().map(|r| r.0))
        .collect();
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else if lo.is_finite() {
        (lo - 0.5, lo + 0.5)
    } else {
        (0.0, 1.0)
    };
    let pad = (hi - lo) * 0.08;
    let mut rate_series = Vec::new();
    let mut time_series = Vec::new();
    for (k, sweep) in sweeps.iter().enumerate() {
        let colour = svg::PALETTE[k % svg::PALETTE.len()].to_string();
        let mut rate = Vec::new();
        let mut time = Vec::new();
        for r in results {
            let Some((_, f)) = r.by_sweep.iter().find(|(s, _)| s == sweep.as_str()) else {
                continue;
            };
            if let (Some(c), Some([a, b])) = (f.capture_rate, f.capture_rate_ci95) {
                rate.push([r.value, 100.0 * c, 100.0 * a, 100.0 * b]);
            }
            let s = &f.interception_time_s;
            if let (Some(m), Some(a), Some(b)) = (s.median, s.p10, s.p90) {
                time.push([r.value, m, a, b]);
            }
        }
        rate_series.push(Series {
            label: format!("{} sweep", sweep.as_str()),
            colour: colour.clone(),
            points: rate,
        });
        time_series.push(Series {
            label: format!("{} sweep", sweep.as_str()),
            colour,
            points: time,
        });
    }
    let rate_lo = rate_series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p[2]))
        .fold(100.0_f64, f64::min);
    let rate_lo = ((rate_lo - 2.0) / 10.0).floor().max(0.0) * 10.0;
    let time_hi = time_series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p[3]))
        .fold(1.0_f64, f64::max)
        * 1.1;
    let note = if refused.is_empty() {
        String::new()
    } else {
        format!(
            "refused by the scenario validator (not played): {}",
            refused
                .iter()
                .map(|r| format!("{}", r.0))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let mut ticks = values.clone();
    ticks.sort_by(f64::total_cmp);
    ticks.dedup();
    svg::line_plot(
        &format!("Paper scenario, {} varied", param.name()),
        param.axis(),
        [lo - pad, hi + pad],
        &ticks,
        &[
            Panel {
                title: "capture rate (%), Wilson 95 % interval",
                y_label: "capture rate (%)",
                y_range: [rate_lo, 101.0],
                series: &rate_series,
            },
            Panel {
                title: "interception time (s), median with p10–p90",
                y_label: "interception time (s)",
                y_range: [0.0, time_hi],
                series: &time_series,
            },
        ],
        true,
        &note,
    )
}
