//! The strategy variants: each baseline does what it says, every strategy is deterministic
//! in-process, and the command line selects them by name and refuses unknown names.

#![allow(clippy::unwrap_used)]

use pegsim::inproc::simulate;
use pegsim_geometry::LoadScenario;
use pegsim_geometry::{closest_on_segment, v2};
use pegsim_interfaces::scenario::{
    EvaderStrategy, FixedStart, PursuerStrategy, Scenario, StartSpec,
};
use pegsim_interfaces::{AgentId, N_PURSUERS};
use pegsim_world::{Frame, World};

fn with(pursuers: PursuerStrategy, evader: EvaderStrategy) -> Scenario {
    let mut s = Scenario::paper();
    s.set_pursuer_strategy(pursuers);
    s.set_evader_strategy(evader);
    s
}

fn frames(scenario: Scenario, seed: u64) -> (pegsim::GameSummary, Vec<Frame>) {
    let mut frames = Vec::new();
    let summary = simulate(scenario, seed, &mut frames).unwrap();
    (summary, frames)
}

/// A paper-room scenario whose evader starts at a fixed pose.
fn fixed_start(mut s: Scenario, x: f64, y: f64, heading: f64) -> Scenario {
    s.source.evader.start = StartSpec::Fixed(FixedStart { x, y, heading });
    Scenario::from_file(s.source).unwrap()
}

#[test]
fn every_strategy_pairing_is_deterministic_and_the_strategies_change_the_game() {
    let seed = 5;
    let (default, _) = frames(Scenario::paper(), seed);
    for &p in PursuerStrategy::ALL {
        for &e in EvaderStrategy::ALL {
            let s = with(p, e);
            let (a, fa) = frames(s.clone(), seed);
            let (b, fb) = frames(s, seed);
            assert_eq!(a, b, "{p} vs {e}");
            assert_eq!(fa, fb, "{p} vs {e}");
            let is_default = p == PursuerStrategy::Paper && e == EvaderStrategy::Paper;
            // The ablation's readings of the paper differ from `paper` only in some situations
            // (three pursuers seen, a wall ahead, the capture phase), which one game need not
            // reach: they are deterministic here; that they differ where they should is tested
            // in the evader's and the lab's tests (readings, ablation).
            let paper_pursuers = matches!(
                p,
                PursuerStrategy::Paper
                    | PursuerStrategy::PaperMatched
                    | PursuerStrategy::PaperMatchedCapture
            );
            let paper_evader = matches!(
                e,
                EvaderStrategy::Paper
                    | EvaderStrategy::PaperLiteralTurn
                    | EvaderStrategy::PaperNoSlide
            );
            if paper_pursuers && paper_evader && !is_default {
                continue;
            }
            assert_eq!(
                a.trajectory_hash == default.trajectory_hash,
                is_default,
                "{p} vs {e}: only the default pairing plays the default game"
            );
        }
    }
}

#[test]
fn the_world_grants_full_information_only_where_the_scenario_says() {
    let far = |s: Scenario| {
        // Evader far from every pursuer (beyond D).
        let world = World::new(fixed_start(s, 5.0, 4.0, 0.0), 1).unwrap();
        let p1 = world.observe(AgentId::Pursuer(1));
        let ev = world.observe(AgentId::Evader);
        (p1, ev)
    };
    let (p1, ev) = far(Scenario::paper());
    assert!(
        p1.seen().all(|r| r.index != 0),
        "paper pursuers see within D only"
    );
    assert_eq!(p1.room.known, 0);
    assert_eq!(ev.gate.known, 0, "the paper evader does not know the gate");
    let (p1, ev) = far(with(PursuerStrategy::Voronoi, EvaderStrategy::GateAware));
    assert_eq!(p1.seen().count(), 3, "omniscient pursuers see every robot");
    assert!(p1.seen().any(|r| r.index == 0));
    assert_eq!(p1.room.polygon(), Scenario::paper().vertices.as_slice());
    assert_eq!(p1.strategy, PursuerStrategy::Voronoi.code());
    assert_eq!(ev.gate.known, 1, "the gate-aware evader is told the gate");
    assert_eq!(ev.gate.o2, [1.0, 0.0]);
    assert_eq!(ev.strategy, EvaderStrategy::GateAware.code());
}

#[test]
fn gate_guards_stay_near_the_gate() {
    let s = with(PursuerStrategy::GateGuard, EvaderStrategy::Paper);
    let d = s.params.sensing_range;
    let [o1, o2] = s.gate;
    for seed in 1..=4 {
        let (summary, fs) = frames(s.clone(), seed);
        let last = fs.last().unwrap();
        for f in [&fs[fs.len() / 2], last] {
            for k in 1..=N_PURSUERS {
                let p = v2([f.poses[k][0], f.poses[k][1]]);
                let off = (closest_on_segment(p, v2(o1), v2(o2)) - p).norm();
                assert!(
                    off <= 2.5 * d,
                    "seed {seed}: P{k} {off:.2} m from the gate at tick {} ({})",
                    f.tick,
                    summary.outcome
                );
            }
        }
    }
}

#[test]
fn the_gate_aware_evader_heads_for_the_gate() {
    // From the far corner, with no pursuer in view, every second brings it nearer the gate.
    let s = fixed_start(
        with(PursuerStrategy::GateGuard, EvaderStrategy::GateAware),
        5.5,
        4.5,
        0.0,
    );
    let [o1, o2] = s.gate;
    let (_, fs) = frames(s, 1);
    let gate_distance = |f: &Frame| {
        let e = v2([f.poses[0][0], f.poses[0][1]]);
        (closest_on_segment(e, v2(o1), v2(o2)) - e).norm()
    };
    let at: Vec<f64> = [0, 100, 200, 300, 400]
        .iter()
        .map(|&t| gate_distance(&fs[t]))
        .collect();
    // The first second it also turns round (it starts facing away); then it closes at nearly
    // full speed (0.5 m/s).
    assert!(at[1] < at[0], "not closing on the gate: {at:?}");
    for w in at[1..].windows(2) {
        assert!(w[1] < w[0] - 0.4, "not closing on the gate: {at:?}");
    }
    // The paper evader, which does not know the gate, from the same start heads along its
    // heading (+x, away from the gate).
    let paper = fixed_start(Scenario::paper(), 5.5, 4.5, 0.0);
    let (_, fp) = frames(paper, 1);
    assert!(gate_distance(&fp[100]) > gate_distance(&fp[0]));
}

#[test]
fn the_random_walk_is_a_walk_and_the_same_for_the_same_seed() {
    let s = with(PursuerStrategy::GateGuard, EvaderStrategy::RandomWalk);
    let (a, fa) = frames(s.clone(), 21);
    let (b, _) = frames(s.clone(), 21);
    let (c, _) = frames(s, 22);
    assert_eq!(a.trajectory_hash, b.trajectory_hash);
    assert_ne!(a.trajectory_hash, c.trajectory_hash);
    // It turns: over the first 20 s its heading takes several distinct values.
    let mut headings: Vec<i64> = fa
        .iter()
        .take(2000)
        .map(|f| (f.poses[0][2] * 10.0).round() as i64)
        .collect();
    headings.sort_unstable();
    headings.dedup();
    assert!(headings.len() > 5, "{headings:?}");
}

fn pegsim(args: &[&str]) -> std::process::Output {
    let domain = pegsim_transport::Domain::scratch("cli");
    std::process::Command::new(env!("CARGO_BIN_EXE_pegsim"))
        .args(args)
        .env(pegsim_transport::DOMAIN_ENV, domain.prefix())
        .output()
        .unwrap()
}

#[test]
fn the_command_line_selects_strategies_and_refuses_unknown_names() {
    for args in [
        &["sim", "--pursuers", "hunter"][..],
        &["sim", "--evader", "gate-guard"][..],
        &["batch", "--runs", "1", "--pursuers", "Voronoi"][..],
        &["batch", "--runs", "1", "--evader", "random"][..],
    ] {
        let out = pegsim(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("strategy") && err.contains("expected one of"),
            "{args:?}: {err}"
        );
    }
    let sim = pegsim(&[
        "sim",
        "--seed",
        "3",
        "--json",
        "--pursuers",
        "greedy",
        "--evader",
        "random-walk",
    ]);
    assert!(sim.status.success());
    let v: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let want = simulate(
        with(PursuerStrategy::Greedy, EvaderStrategy::RandomWalk),
        3,
        &mut (),
    )
    .unwrap();
    assert_eq!(v["trajectory_hash"], want.trajectory_hash.as_str());
}
