//! `pegsim study degraded`: what the team does without one or two of its robots. Pursuers are
//! lost at the moment of detection (the first tick some pursuer sees the evader) and never come
//! back, under the `stall` policy's rules: a lost robot stands still where it is (an obstacle
//! the evader still sees and avoids), sends nothing, and the coordinator tells the others it
//! is gone, so they re-assign roles (STRATEGY.md section 6).
//!
//! The games are in-process: [`DegradedLink`] is the in-memory transport with the lost
//! pursuers' commands and team messages dropped and the coordinator's alive flags cleared,
//! which is what a `stall` run over iceoryx2 gives for a pursuer that is killed and not
//! restarted (the world stops a robot whose command misses the deadline; the coordinator
//! relays without, and marks as not alive, a pursuer whose message misses it).
//!
//! Which pursuers are lost matters, so the table has a row per choice: the detector (the
//! pursuer that saw the evader first, lowest id on a tie), another one (the lowest id that is
//! not the detector), both of those, and the two that are not the detector.

use std::convert::Infallible;

use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{GroundTruth, Observation, WheelCommand, N_PURSUERS, N_ROBOTS};
use pegsim_world::service::{self, WorldLink};
use pegsim_world::{GameSummary, World};

use super::{csv, md_table, median_cell, provenance, with_sweep, Common, Figures, Job, Report};
use crate::batch::game_seed;
use crate::inproc::{GameError, InMemoryTransport};

/// Games per loss and sweep by default.
pub const DEFAULT_RUNS: u64 = 200;

/// Which pursuers are lost at detection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    /// Nobody (the reference).
    None,
    /// The pursuer that saw the evader first.
    Detector,
    /// The lowest-id pursuer that is not the detector.
    Other,
    /// The detector and the lowest-id other.
    DetectorAndOther,
    /// The two that are not the detector (it pursues alone).
    BothOthers,
}

impl Loss {
    /// Table order.
    pub const ALL: [Loss; 5] = [
        Loss::None,
        Loss::Detector,
        Loss::Other,
        Loss::DetectorAndOther,
        Loss::BothOthers,
    ];

    /// How many pursuers it removes.
    pub fn count(self) -> usize {
        match self {
            Loss::None => 0,
            Loss::Detector | Loss::Other => 1,
            Loss::DetectorAndOther | Loss::BothOthers => 2,
        }
    }

    /// The table's words for it.
    pub fn label(self) -> &'static str {
        match self {
            Loss::None => "none",
            Loss::Detector => "the detector",
            Loss::Other => "another",
            Loss::DetectorAndOther => "the detector and another",
            Loss::BothOthers => "both others (the detector alone)",
        }
    }

    /// The pursuers (0-based) lost when pursuer `detector` (0-based) saw the evader first.
    pub fn lost(self, detector: usize) -> [bool; N_PURSUERS] {
        let others: Vec<usize> = (0..N_PURSUERS).filter(|&p| p != detector).collect();
        let mut lost = [false; N_PURSUERS];
        let mut lose = |p: usize| lost[p] = true;
        match self {
            Loss::None => {}
            Loss::Detector => lose(detector),
            Loss::Other => lose(others[0]),
            Loss::DetectorAndOther => {
                lose(detector);
                lose(others[0]);
            }
            Loss::BothOthers => others.iter().for_each(|&p| lose(p)),
        }
        lost
    }
}

/// The in-memory transport with pursuers lost from the first tick of detection on.
#[derive(Debug, Clone)]
pub struct DegradedLink {
    bus: InMemoryTransport,
    loss: Loss,
    lost: [bool; N_PURSUERS],
    /// The tick the loss took effect, once it has.
    pub lost_since: Option<u64>,
}

impl DegradedLink {
    /// Lose `loss` at detection.
    pub fn new(loss: Loss) -> DegradedLink {
        DegradedLink {
            bus: InMemoryTransport::default(),
            loss,
            lost: [false; N_PURSUERS],
            lost_since: None,
        }
    }
}

/// The first pursuer (0-based) whose observation shows the evader.
fn detector(observations: &[Observation; N_ROBOTS]) -> Option<usize> {
    (0..N_PURSUERS).find(|&p| {
        observations[p + 1]
            .robots
            .iter()
            .any(|r| r.present == 1 && r.index == 0)
    })
}

impl WorldLink for DegradedLink {
    type Error = Infallible;

    fn publish(
        &mut self,
        observations: &[Observation; N_ROBOTS],
        truth: &GroundTruth,
    ) -> Result<(), Infallible> {
        if self.lost_since.is_none() {
            if let Some(d) = detector(observations) {
                self.lost = self.loss.lost(d);
                self.lost_since = Some(truth.tick);
            }
        }
        self.bus.publish(observations, truth)
    }

    fn collect(&mut self, tick: u64) -> Result<[Option<WheelCommand>; N_ROBOTS], Infallible> {
        let mut commands = self.bus.collect(tick)?;
        if self.lost.iter().any(|&l| l) {
            // A lost pursuer's command and message never arrive; the coordinator relays the
            // others' and marks it not alive, as it does under stall.
            let mut relay = self.bus.coordinator.clone();
            for (p, &lost) in self.lost.iter().enumerate() {
                if lost {
                    commands[p + 1] = None;
                    self.bus.team_up[p] = None;
                }
                relay.set_alive(p as u8 + 1, !lost);
            }
            self.bus.team_down = relay.relay(tick, &self.bus.team_up);
        }
        Ok(commands)
    }
}

/// Play one game losing `loss` at detection.
pub fn play(scenario: Scenario, seed: u64, loss: Loss) -> Result<GameSummary, GameError> {
    let mut world = World::new(scenario, seed)?;
    let mut link = DegradedLink::new(loss);
    service::run(&mut world, &mut link, &mut ())?;
    Ok(GameSummary::from_world(&world, "in-process"))
}

/// One row of the table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DegradedRow {
    /// Which pursuers were lost.
    pub loss: Loss,
    /// How many.
    pub lost: usize,
    /// The sweep.
    pub sweep: String,
    /// The figures.
    pub figures: Figures,
}

/// Run the study on `scenario`, `runs` games per loss and sweep (the same seeds for every
/// loss, so rows differ only by the loss).
pub fn study(scenario: &Scenario, runs: u64, common: &Common) -> anyhow::Result<Report> {
    let runs = runs.max(1);
    let mut rows = Vec::new();
    for &sweep in &common.sweeps {
        let scenario = with_sweep(scenario, sweep);
        let scenarios = [scenario];
        let jobs: Vec<Job> = (0..runs)
            .map(|i| Job {
                scenario: 0,
                seed: game_seed(common.seed, i),
            })
            .collect();
        for loss in Loss::ALL {
            let label = format!("{} sweep, lost: {}", sweep.as_str(), loss.label());
            let progress = common.progress(&label);
            let games =
                super::run_games_with(&scenarios, &jobs, common.jobs, &progress, &|s, j| {
                    play(s.clone(), j.seed, loss)
                })?;
            rows.push(DegradedRow {
                loss,
                lost: loss.count(),
                sweep: sweep.as_str().to_string(),
                figures: Figures::of(&games),
            });
        }
    }
    Ok(report(scenario, runs, common, &rows))
}

fn report(scenario: &Scenario, runs: u64, common: &Common, rows: &[DegradedRow]) -> Report {
    let header = [
        "sweep",
        "pursuers lost at detection",
        "games",
        "captured",
        "escaped",
        "timeout",
        "capture rate [95 % CI]",
        "interception s, median (p10–p90)",
        "game time s, median (p10–p90)",
    ];
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let f = &r.figures;
            vec![
                r.sweep.clone(),
                format!("{} ({})", r.lost, r.loss.label()),
                f.runs.to_string(),
                f.captured.to_string(),
                f.escaped.to_string(),
                f.timeout.to_string(),
                f.rate_cell(),
                median_cell(&f.interception_time_s),
                median_cell(&f.game_time_s),
            ]
        })
        .collect();
    let sweeps: Vec<&str> = common.sweeps.iter().map(|s| s.as_str()).collect();
    let command = format!(
        "pegsim study degraded --runs {runs} --seed {} --sweep {}",
        common.seed,
        if sweeps.len() == 1 { sweeps[0] } else { "both" }
    );
    let markdown = format!(
        "## Degraded teams\n\n\
         Pursuers lost at detection (the first tick a pursuer sees the evader) and never \
         back, under `stall`: a lost robot stands still, sends nothing, and the coordinator \
         marks it not alive, so the others re-assign roles. {runs} games of `{}` per row, the \
         same seeds in every row.\n\n{}\n{}",
        scenario.name,
        md_table(&header, &cells),
        provenance(&command, common)
    );
    let csv_rows: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let f = &r.figures;
            vec![
                r.sweep.clone(),
                format!("{:?}", r.loss),
                r.lost.to_string(),
                f.runs.to_string(),
                f.captured.to_string(),
                f.escaped.to_string(),
                f.timeout.to_string(),
                super::csv_opt(f.capture_rate),
                super::csv_opt(f.interception_time_s.median),
                super::csv_opt(f.game_time_s.median),
            ]
        })
        .collect();
    let csv_text = csv(
        &[
            "sweep",
            "loss",
            "lost",
            "runs",
            "captured",
            "escaped",
            "timeout",
            "capture_rate",
            "interception_median_s",
            "game_time_median_s",
        ],
        &csv_rows,
    );
    Report {
        name: "degraded".into(),
        files: vec![
            ("degraded.md".into(), markdown.clone()),
            ("degraded.csv".into(), csv_text),
        ],
        markdown,
        counterexamples: Vec::new(),
        json: serde_json::json!({ "runs": runs, "rows": rows }),
        batch: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_geometry::LoadScenario;

    fn paper() -> Scenario {
        Scenario::resolve("paper").expect("the built-in scenario")
    }

    #[test]
    fn losses_pick_the_detector_and_the_others() {
        assert_eq!(Loss::None.lost(1), [false; 3]);
        assert_eq!(Loss::Detector.lost(1), [false, true, false]);
        assert_eq!(Loss::Other.lost(1), [true, false, false]);
        assert_eq!(Loss::Other.lost(0), [false, true, false]);
        assert_eq!(Loss::DetectorAndOther.lost(2), [true, false, true]);
        assert_eq!(Loss::BothOthers.lost(2), [true, true, false]);
        for loss in Loss::ALL {
            for d in 0..3 {
                assert_eq!(loss.lost(d).iter().filter(|&&l| l).count(), loss.count());
            }
        }
    }

    /// Losing nobody is the ordinary game, bit for bit.
    #[test]
    fn losing_nobody_is_the_ordinary_game() {
        for seed in 1..=3 {
            let ordinary = crate::inproc::simulate(paper(), seed, &mut ()).expect("game");
            let degraded = play(paper(), seed, Loss::None).expect("game");
            assert_eq!(degraded.trajectory_hash, ordinary.trajectory_hash);
        }
    }

    /// A lost pursuer stands still from the tick of detection to the end, and the team goes
    /// on without it (the game differs from the ordinary one and still ends).
    #[test]
    fn a_lost_pursuer_stands_still_from_detection_on() {
        let seed = 4;
        let mut world = World::new(paper(), seed).expect("world");
        let mut link = DegradedLink::new(Loss::Detector);
        let mut frames: Vec<pegsim_world::Frame> = Vec::new();
        service::run(&mut world, &mut link, &mut frames).expect("game");
        let since = link.lost_since.expect("the evader was detected");
        let lost: Vec<usize> = (0..3).filter(|&p| link.lost[p]).collect();
        assert_eq!(lost.len(), 1);
        let robot = lost[0] + 1;
        let at = frames[since as usize].poses[robot];
        for f in &frames[since as usize..] {
            assert!(!f.commanded[robot], "{f:?}");
            assert_eq!(f.wheels[robot], [0.0, 0.0]);
            assert_eq!(
                f.poses[robot], at,
                "the lost robot moved at tick {}",
                f.tick
            );
        }
        assert!(frames[..since as usize].iter().all(|f| f.commanded[robot]));
        let ordinary = crate::inproc::simulate(paper(), seed, &mut ()).expect("game");
        let summary = GameSummary::from_world(&world, "in-process");
        assert_ne!(summary.trajectory_hash, ordinary.trajectory_hash);
        assert!(["captured", "escaped", "timeout"].contains(&summary.outcome.as_str()));
    }
}
