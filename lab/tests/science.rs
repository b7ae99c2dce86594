//! The studies of issue #13: the ablation (one row per reading, stillness accounted), the
//! stall account of the paper games, the adversary search (CMA-ES over the evader family) and
//! its held-out evaluation, and the stillness sink they rely on. Sizes are tiny: these check what the studies write and that
//! the pieces fit, not the figures (those are docs/results.md's).

use pegsim_evader::adversary::{self, Params, BOUNDS};
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{EvaderStrategy, PursuerStrategy, Scenario, SweepKind};
use pegsim_lab::stillness::{Place, StillnessSink, STILL_S};
use pegsim_lab::study::{ablation, adversary as adv, stall, Common};
use pegsim_world::service::FrameSink;

fn quiet(seed: u64) -> Common {
    Common {
        jobs: 2,
        ..Common::new(seed)
    }
}

#[test]
fn stillness_sink_finds_the_longest_stretch_and_where_it_was() {
    let scenario = Scenario::paper();
    let mut sink = StillnessSink::new(&scenario);
    // The play of a real game gives frame layouts; move its evader by hand.
    let mut frames = Vec::new();
    pegsim_lab::play(scenario.clone(), 2, &mut frames).expect("plays");
    let mut frame = frames[0].clone();
    let dt = scenario.params.dt;
    // 1 s running along y = 3, then 3 s standing at the left wall (x = r), then 0.5 s more.
    let mut t = 0.0;
    let mut feed = |x: f64, y: f64, t: f64, sink: &mut StillnessSink| {
        frame.time = t;
        frame.poses[0] = [x, y, 0.0];
        sink.frame(&frame).expect("frame");
    };
    for k in 0..100 {
        feed(2.0 - k as f64 * 0.005, 3.0, t, &mut sink);
        t += dt;
    }
    for _ in 0..300 {
        feed(0.1, 3.0, t, &mut sink);
        t += dt;
    }
    for k in 0..50 {
        feed(0.1 + k as f64 * 0.005, 3.0, t, &mut sink);
        t += dt;
    }
    let still = sink.result().expect("a stretch over 2 s");
    assert!(still.seconds > STILL_S && still.seconds < 3.1, "{still:?}");
    assert_eq!(still.place, Place::Wall);
    assert!((still.at[0] - 0.1).abs() < 1e-9);

    // A game that never stops reports nothing.
    let mut running = StillnessSink::new(&scenario);
    for (k, f) in frames.iter().take(250).enumerate() {
        let mut f = f.clone();
        f.poses[0] = [1.0 + k as f64 * 0.004, 2.0, 0.0];
        running.frame(&f).expect("frame");
    }
    assert_eq!(running.result(), None);
}

/// The paper evader in games where `pegsim study stall --runs 10000` found it standing still
/// for more than 2 s before the fixes of the grazing wall, the rocking in a corner and the
/// slide along the gate line (docs/strategy-notes.md, "Evader"): none stands still now.
#[test]
fn the_evaders_that_stood_still_in_10000_paper_games_keep_moving() {
    let cases = [
        // Straight at a grazing angle into the far wall: 117.8 s at (4.50, 5.40), timeout.
        (SweepKind::Paper, 13_384_959_542_097_133_659u64),
        // Rocking on the spot, wall-following near a corner: 17.2 s at (0.32, 4.74).
        (SweepKind::Paper, 3_080_900_335_891_161_575),
        // The same, 112.7 s at (6.03, 4.49), timeout.
        (SweepKind::Paper, 3_463_290_623_159_798_050),
        // Sliding along the gate line aimed exactly along it: 2.05 s at (1.82, 0.10).
        (SweepKind::Default, 18_054_407_173_042_523_178),
    ];
    for (sweep, seed) in cases {
        let mut scenario = Scenario::paper();
        scenario.set_sweep(sweep);
        let mut sink = StillnessSink::new(&scenario);
        let game = pegsim_lab::simulate(scenario, seed, &mut sink).expect("game");
        assert_eq!(
            sink.result(),
            None,
            "{} sweep, seed {seed}: {}",
            sweep.as_str(),
            game.outcome
        );
        assert_ne!(game.outcome, "timeout", "seed {seed}");
    }
}

#[test]
fn stall_study_accounts_every_game_of_each_sweep() {
    let report = stall::study(3, &quiet(1)).expect("study");
    assert_eq!(report.name, "stall");
    let csv = report.file("stall.csv").expect("csv");
    let sweeps = report.json["sweeps"].as_array().expect("sweeps");
    assert_eq!(sweeps.len(), 2, "both sweeps by default");
    let mut listed = 0;
    for s in sweeps {
        assert_eq!(s["games"], 3);
        let outcomes: u64 = s["outcomes"]
            .as_array()
            .expect("outcomes")
            .iter()
            .map(|v| v.as_u64().expect("count"))
            .sum();
        assert_eq!(outcomes, 3, "every game has one outcome");
        listed += s["still"].as_array().expect("still").len();
    }
    assert_eq!(
        csv.lines().count(),
        1 + listed,
        "one CSV row per still game"
    );
    assert!(report.markdown.contains("| default | 3 |"));
    assert!(report.markdown.contains("| paper | 3 |"));
}

#[test]
fn ablation_plays_every_reading_on_the_same_seeds_and_writes_its_files() {
    let report = ablation::study(1, &quiet(5)).expect("study");
    assert_eq!(report.name, "ablation");
    for f in ["ablation.md", "ablation.csv", "ablation-still.csv"] {
        assert!(report.file(f).is_some(), "{f} written");
    }
    let csv = report.file("ablation.csv").expect("csv");
    assert_eq!(csv.lines().count(), 1 + ablation::ROWS.len());
    for row in ablation::ROWS {
        assert!(report.markdown.contains(row.quote), "{} quoted", row.key);
        let s = row.scenario().expect("scenario");
        assert_eq!(s.pursuer_strategy, row.pursuers);
        assert_eq!(s.evader_strategy, row.evader);
    }
    let eps = ablation::ROWS
        .iter()
        .find(|r| r.epsilon.is_some())
        .expect("an ε row");
    assert_eq!(
        eps.scenario().expect("scenario").params.capture_epsilon,
        eps.epsilon.expect("ε")
    );
    let rows = report.json["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), ablation::ROWS.len());
}

#[test]
fn adversary_search_returns_a_replayable_file_inside_the_bounds() {
    let config = adv::SearchConfig {
        targets: vec![adv::Target::Improved],
        generations: 1,
        population: 4,
        train_runs: 1,
        train_seed: 77,
    };
    let found = adv::search(adv::Target::Improved, &config, &quiet(1)).expect("search");
    assert!(found.best_objective <= found.start_objective);
    assert_eq!(found.file.name, "adversary-improved");
    let text = toml::to_string(&found.file).expect("toml");
    let again = adversary::parse(&text).expect("parses");
    assert_eq!(again, found.file);
    let v = again.params.to_vec();
    for (i, (name, lo, hi)) in BOUNDS.iter().enumerate() {
        assert!(v[i] >= *lo && v[i] <= *hi, "{name} = {}", v[i]);
    }
    // The found parameters play deterministically.
    let scenario = adv::Target::Improved
        .pairing(EvaderStrategy::AdversaryImproved)
        .scenario();
    let a =
        pegsim_lab::inproc::simulate_adversary(scenario.clone(), 3, again.params).expect("game");
    let b = pegsim_lab::inproc::simulate_adversary(scenario, 3, again.params).expect("game");
    assert_eq!(a.trajectory_hash, b.trajectory_hash);
}

#[test]
fn named_adversary_plays_the_same_game_as_its_parameters() {
    let target = adv::Target::Voronoi;
    let scenario = target.pairing(target.adversary()).scenario();
    assert_eq!(scenario.pursuer_strategy, PursuerStrategy::Voronoi);
    let params = Params::of(target.adversary()).expect("compiled-in file");
    let named = pegsim_lab::simulate(scenario.clone(), 9, &mut ()).expect("game");
    let by_params = pegsim_lab::inproc::simulate_adversary(scenario, 9, params).expect("game");
    assert_eq!(named.trajectory_hash, by_params.trajectory_hash);
    let gate_aware = pegsim_lab::simulate(
        target.pairing(EvaderStrategy::GateAware).scenario(),
        9,
        &mut (),
    )
    .expect("game");
    assert_ne!(named.trajectory_hash, gate_aware.trajectory_hash);
}

#[test]
fn adversary_study_writes_table_svg_and_refuses_training_seeds_as_held_out() {
    let report = adv::study(1, &[adv::Target::Improved], &quiet(1)).expect("study");
    assert!(report
        .file("adversary.svg")
        .is_some_and(|s| s.starts_with("<svg")));
    let csv = report.file("adversary.csv").expect("csv");
    assert_eq!(csv.lines().count(), 1 + 2, "gate-aware and its adversary");
    assert!(report.markdown.contains("adversary-improved"));
    use clap::Parser;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: pegsim_lab::study::StudyArgs,
    }
    let cli = Cli::try_parse_from(["study", "adversary", "--search", "--train-seed", "1"])
        .expect("parses");
    let err = pegsim_lab::study::run(cli.args).expect_err("training seeds = held-out seeds");
    assert!(err.to_string().contains("--train-seed"), "{err}");
}
