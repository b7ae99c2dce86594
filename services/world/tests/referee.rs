//! The referee: capture (Eq. 1), escape through the gate, timeout; nothing happens after the
//! end; detection and the paper's sufficient condition are booked at the right tick.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]

use pegsim_geometry::LoadScenario;
use std::f64::consts::{FRAC_PI_2, PI};

use pegsim_geometry::{angle_of, v2, wrap_angle, Vec2};
use pegsim_interfaces::scenario::{Scenario, PAPER_TOML};
use pegsim_interfaces::{AgentId, Outcome, Pose, WheelCommand, N_ROBOTS};
use pegsim_world::{pursuer_starts, Frame, World};
use proptest::prelude::*;

/// The paper's room with a 3 m gate in the middle of the floor: between the pursuers' starts
/// (1.5, 2.5, 3.5 on y = 0.1) there is room for the evader to pass.
const WIDE_GATE_TOML: &str = r#"name = "wide gate"
[environment]
vertices = [[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]]
gate = [[1.0, 0.0], [4.0, 0.0]]
[evader]
start = "random"
"#;

/// The paper's room with the longest gate allowed, 6D, from the corner.
const LONG_GATE_TOML: &str = r#"name = "long gate"
[environment]
vertices = [[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]]
gate = [[0.0, 0.0], [6.0, 0.0]]
[evader]
start = "random"
"#;

fn with_evader(text: &str, x: f64, y: f64, heading: f64) -> Scenario {
    let fixed = format!("start = {{ x = {x:?}, y = {y:?}, heading = {heading:?} }}");
    Scenario::from_toml(&text.replace("start = \"random\"", &fixed)).expect("valid scenario")
}

fn command(world: &World, agent: usize, left: f64, right: f64) -> WheelCommand {
    WheelCommand {
        agent: agent as u8,
        tick: world.tick(),
        left,
        right,
        ..WheelCommand::default()
    }
}

/// One step with `wheels[i]` for robot i (`None`: no command).
fn step(world: &mut World, wheels: [Option<(f64, f64)>; N_ROBOTS]) -> Option<Frame> {
    let mut cmds = [None; N_ROBOTS];
    for (i, w) in wheels.iter().enumerate() {
        cmds[i] = w.map(|(l, r)| command(world, i, l, r));
    }
    world.step(&cmds)
}

fn position(p: &Pose) -> Vec2 {
    v2(p.position())
}

fn nearest_pursuer(poses: &[Pose; N_ROBOTS]) -> f64 {
    (1..N_ROBOTS)
        .map(|i| (position(&poses[i]) - position(&poses[0])).norm())
        .fold(f64::INFINITY, f64::min)
}

/// What the referee must say about the poses of tick `tick`.
fn referee(world: &World) -> Outcome {
    let params = world.scenario().params;
    let poses = world.poses();
    if nearest_pursuer(poses) <= 2.0 * params.radius + params.capture_epsilon {
        Outcome::Captured
    } else if world.arena().escaped(position(&poses[0])) {
        Outcome::Escaped
    } else if world.tick() >= world.scenario().max_ticks() {
        Outcome::Timeout
    } else {
        Outcome::Running
    }
}

/// After the end: `step` returns `None` for any commands and changes nothing; every agent is
/// told the game is over.
fn assert_frozen(world: &mut World) {
    let outcome = world.outcome();
    assert_ne!(outcome, Outcome::Running);
    let before = (
        world.tick(),
        *world.poses(),
        world.bookkeeping().clone(),
        world.trajectory_hash(),
        world.truth(),
    );
    assert_eq!(world.bookkeeping().end_tick, Some(world.tick()));
    for _ in 0..3 {
        assert!(step(world, [Some((0.5, 0.5)); N_ROBOTS]).is_none());
        let mut bad = command(world, 0, 0.5, 0.5);
        bad.tick += 7;
        assert!(world.step(&[Some(bad), None, None, None]).is_none());
    }
    let after = (
        world.tick(),
        *world.poses(),
        world.bookkeeping().clone(),
        world.trajectory_hash(),
        world.truth(),
    );
    assert_eq!(before, after);
    assert_eq!(world.outcome(), outcome);
    for agent in AgentId::ALL {
        assert_eq!(world.observe(agent).game_over, 1);
    }
}

/// The evader drives straight at P2, which stands still: captured at the first tick the
/// centres are within 2r + ε = 0.21, not before. Start 1.1025 from P2, closing 0.005 a tick:
/// 1.1025 − 0.005·k ≤ 0.21 first at k = 179.
#[test]
fn captured_when_the_distance_first_reaches_2r_plus_epsilon() {
    let mut world = World::new(with_evader(PAPER_TOML, 0.5, 1.2025, -FRAC_PI_2), 0).expect("world");
    let limit = 2.0 * 0.1 + 0.01;
    while world.outcome() == Outcome::Running {
        let frame = step(&mut world, [Some((0.5, 0.5)), None, None, None]).expect("frame");
        let d = nearest_pursuer(world.poses());
        assert_eq!(
            world.outcome() == Outcome::Captured,
            d <= limit,
            "tick {} distance {d}",
            world.tick()
        );
        assert_eq!(frame.outcome, world.outcome().code());
    }
    assert_eq!(world.outcome(), Outcome::Captured);
    assert_eq!(world.tick(), 179);
    assert_eq!(world.bookkeeping().end_tick, Some(179));
    assert_frozen(&mut world);
}

/// Both drive: P2 turns to face the evader, then they close at 0.01 m a tick.
#[test]
fn captured_when_both_drive_together() {
    let mut world = World::new(with_evader(PAPER_TOML, 0.5, 1.6, -FRAC_PI_2), 0).expect("world");
    let params = world.scenario().params;
    let limit = 2.0 * params.radius + params.capture_epsilon;
    // P2 from π/4 to π/2 in 20 ticks: ω = (π/4)/0.2 s, wheels ∓ω·L/2.
    let w = (PI / 4.0) / (20.0 * params.dt) * params.axle / 2.0;
    for _ in 0..20 {
        step(&mut world, [Some((0.5, 0.5)), None, Some((-w, w)), None]).expect("frame");
        assert_eq!(world.outcome(), Outcome::Running);
    }
    assert!((world.poses()[2].heading - FRAC_PI_2).abs() < 1e-9);
    let mut last = nearest_pursuer(world.poses());
    while world.outcome() == Outcome::Running {
        step(&mut world, [Some((0.5, 0.5)), None, Some((0.5, 0.5)), None]).expect("frame");
        let d = nearest_pursuer(world.poses());
        assert!(
            (last - d - 0.01).abs() < 1e-9,
            "closing at 0.01 a tick: {last} -> {d}"
        );
        assert_eq!(
            world.outcome() == Outcome::Captured,
            d <= limit,
            "tick {} distance {d}",
            world.tick()
        );
        last = d;
    }
    assert!(last > limit - 0.01);
    assert_frozen(&mut world);
}

/// The evader drives straight out through the gate between two still pursuers: while its body
/// overlaps the gate's wall it is in the corridor, where it may stand and a pursuer may not;
/// it has escaped at the first tick its centre is beyond the gate's line, 1.2025 / 0.005 →
/// tick 241.
#[test]
fn escaped_through_the_gate_corridor() {
    let mut world =
        World::new(with_evader(WIDE_GATE_TOML, 2.0, 1.2025, -FRAC_PI_2), 0).expect("world");
    let r = world.arena().radius;
    let mut overlapped = 0;
    while world.outcome() == Outcome::Running {
        let before = world.poses()[0];
        step(&mut world, [Some((0.5, 0.5)), None, None, None]).expect("frame");
        let p = position(&world.poses()[0]);
        assert!(
            (before.y - p.y - 0.005).abs() < 1e-12,
            "never held back: {} -> {}",
            before.y,
            p.y
        );
        assert!((p.x - 2.0).abs() < 1e-12);
        let arena = world.arena();
        if p.y >= 0.0 {
            assert_eq!(
                world.outcome(),
                Outcome::Running,
                "tick {} at {p:?}",
                world.tick()
            );
            assert!(arena.allowed(p, true));
        } else {
            assert_eq!(
                world.outcome(),
                Outcome::Escaped,
                "tick {} at {p:?}",
                world.tick()
            );
            assert!(arena.escaped(p));
        }
        if p.y < r - 1e-9 && p.y >= 0.0 {
            overlapped += 1;
            assert!(arena.in_gate_corridor(p));
            assert!(!arena.allowed(p, false), "a pursuer may not stand at {p:?}");
        }
    }
    assert_eq!(world.outcome(), Outcome::Escaped);
    assert_eq!(world.tick(), 241);
    assert_eq!(world.bookkeeping().end_tick, Some(241));
    assert_eq!(overlapped, 20);
    // It passed within D of P1 and P2 on its way out.
    assert!(world.bookkeeping().detection_tick.is_some());
    assert_frozen(&mut world);
}

/// Turn robot `index` in place to `heading` in `ticks` ticks, the others still.
fn turn_to(world: &mut World, index: usize, heading: f64, ticks: u32) {
    let params = world.scenario().params;
    let turn = wrap_angle(heading - world.poses()[index].heading);
    let w = turn * params.axle / (2.0 * f64::from(ticks) * params.dt);
    assert!(w.abs() <= params.max_speed);
    for _ in 0..ticks {
        let mut wheels = [None; N_ROBOTS];
        wheels[index] = Some((-w, w));
        step(world, wheels).expect("frame");
    }
}

/// A pursuer driven straight at the gate stops with its body on it: the gate is the evader's
/// way out only. And the evader driven at the gate's wall outside the corridor (its centre
/// less than r from the gate's end) stops there too.
#[test]
fn pursuers_and_the_evader_outside_the_corridor_cannot_pass() {
    // The evader 0.05 m in from the gate's end at x = 1: its body would scrape the wall.
    let mut world =
        World::new(with_evader(WIDE_GATE_TOML, 1.05, 1.2, -FRAC_PI_2), 0).expect("world");
    let r = world.arena().radius;
    turn_to(&mut world, 2, -FRAC_PI_2, 80);
    for _ in 0..400 {
        step(&mut world, [Some((0.5, 0.5)), None, Some((0.5, 0.5)), None]).expect("frame");
        assert_eq!(world.outcome(), Outcome::Running);
    }
    for i in [0, 2] {
        let p = world.poses()[i];
        assert!((p.y - r).abs() < 2e-9, "robot {i} stopped at {p:?}");
    }
    assert!(!world.arena().in_gate_corridor(position(&world.poses()[0])));
    assert!(
        world.arena().in_gate_corridor(position(&world.poses()[2])),
        "P2 stands in front of the opening"
    );
}

/// `[game] timeout = 1.0` and nobody moves: a timeout at tick 100 exactly.
#[test]
fn timeout_at_tick_100() {
    let text = PAPER_TOML.replace("timeout = 120.0", "timeout = 1.0");
    let mut world = World::new(with_evader(&text, 3.0, 3.0, 0.0), 0).expect("world");
    assert_eq!(world.scenario().max_ticks(), 100);
    let start = *world.poses();
    for k in 1..=100 {
        let frame = world.step(&[None; N_ROBOTS]).expect("frame");
        assert_eq!(frame.tick, k - 1);
        assert_eq!(world.tick(), k);
        let want = if k < 100 {
            Outcome::Running
        } else {
            Outcome::Timeout
        };
        assert_eq!(world.outcome(), want, "tick {k}");
        assert_eq!(frame.outcome, want.code());
    }
    assert_eq!(*world.poses(), start);
    assert_eq!(world.bookkeeping().end_tick, Some(100));
    assert_frozen(&mut world);
}

/// The sufficient condition by hand, true: the paper room, the evader coming straight down at
/// P2 = (0.5, 0.1) from y = 2.0025. P2 sees it first at tick 181 (y = 1.0975, 0.9975 away;
/// P1 is 1.052 away). O' = (0.1, 0), O'' = (0.9, 0). The evader reaches O' first, from
/// √(0.4² + 1.0975²) = 1.168; P1 and P3, the others, reach both ends within
/// √((0.9 − 1/6)² + 0.1²) = 0.740 < 1.168.
#[test]
fn sufficient_condition_holds_by_hand() {
    let mut world = World::new(with_evader(PAPER_TOML, 0.5, 2.0025, -FRAC_PI_2), 0).expect("world");
    for _ in 0..181 {
        step(&mut world, [Some((0.5, 0.5)), None, None, None]).expect("frame");
    }
    assert_eq!(world.bookkeeping().detection_tick, None);
    let e = world.poses()[0];
    assert!((e.y - 1.0975).abs() < 1e-9);
    step(&mut world, [Some((0.5, 0.5)), None, None, None]).expect("frame");
    let book = world.bookkeeping();
    assert_eq!(book.detection_tick, Some(181));
    assert_eq!(book.detector, Some(2));
    let evader_reach = (0.4f64 * 0.4 + 1.0975 * 1.0975).sqrt();
    let guard = ((0.9f64 - 1.0 / 6.0).powi(2) + 0.01).sqrt();
    assert!((evader_reach - 1.168).abs() < 1e-3 && (guard - 0.740).abs() < 1e-3);
    assert_eq!(book.sufficient_condition, Some(guard < evader_reach));
    assert_eq!(book.sufficient_condition, Some(true));
}

/// The sufficient condition by hand, false: a 6 m gate with pursuers at x = 1, 3, 5, the
/// evader coming down at x = 0.3 from y = 1.5. P1 = (1, 0.1) sees it first at tick 138
/// (y = 0.81: √(0.7² + 0.71²) = 0.997). O' = (0.1, 0), O'' = (5.9, 0): the evader is
/// √(0.2² + 0.81²) = 0.834 from O'; the best other pursuer, P2 = (3, 0.1), needs
/// √(2.9² + 0.1²) = 2.902 to reach either end. Then the pursuit-phase distances start.
#[test]
fn sufficient_condition_fails_by_hand_and_pursuit_distances_start_at_detection() {
    let mut world =
        World::new(with_evader(LONG_GATE_TOML, 0.3, 1.5, -FRAC_PI_2), 0).expect("world");
    let starts = pursuer_starts(world.scenario());
    assert!(
        (starts[0].x - 1.0).abs() < 1e-12
            && (starts[1].x - 3.0).abs() < 1e-12
            && (starts[2].x - 5.0).abs() < 1e-12
    );
    for k in 0..=138 {
        assert_eq!(world.bookkeeping().detection_tick, None, "tick {k}");
        step(&mut world, [Some((0.5, 0.5)), None, None, None]).expect("frame");
    }
    let book = world.bookkeeping();
    assert_eq!(book.detection_tick, Some(138));
    assert_eq!(book.detector, Some(1));
    let evader_reach = (0.2f64 * 0.2 + 0.81 * 0.81).sqrt();
    let guard = (2.9f64 * 2.9 + 0.01).sqrt();
    assert!(guard > evader_reach);
    assert_eq!(book.sufficient_condition, Some(false));
    // The step of tick 138 already counts for the pursuit phase: 1 step, then 19 more.
    assert!(
        (book.distances[0] - 0.005).abs() < 1e-12,
        "{}",
        book.distances[0]
    );
    for _ in 0..19 {
        step(&mut world, [Some((0.5, 0.5)), None, None, None]).expect("frame");
    }
    let book = world.bookkeeping();
    assert!(
        (book.distances[0] - 0.1).abs() < 1e-12,
        "{}",
        book.distances[0]
    );
    assert!((book.total_distances[0] - 158.0 * 0.005).abs() < 1e-12);
    assert_eq!(&book.distances[1..], &[0.0; 3]);
}

/// Wheels that take a robot at `p` towards `target` (a plain heading controller).
fn chase(p: &Pose, target: Vec2, max: f64, axle: f64) -> (f64, f64) {
    let e = wrap_angle(angle_of(target - position(p)) - p.heading);
    let v = max * e.cos().max(0.0);
    let omega = (4.0 * e).clamp(-4.0, 4.0);
    let (l, r) = (v - omega * axle / 2.0, v + omega * axle / 2.0);
    let scale = (l.abs().max(r.abs()) / max).max(1.0);
    (l / scale, r / scale)
}

/// The sufficient condition as the paper writes it, for the poses of a frame.
fn sufficient(world: &World, poses: &[[f64; 3]; N_ROBOTS], detector: usize) -> bool {
    let (a, b) = world.arena().inner_gate_ends();
    let at = |i: usize| Vec2::new(poses[i][0], poses[i][1]);
    let evader = (a - at(0)).norm().min((b - at(0)).norm());
    let guard = (1..N_ROBOTS)
        .filter(|&j| j != detector)
        .map(|j| (a - at(j)).norm().max((b - at(j)).norm()))
        .fold(f64::INFINITY, f64::min);
    guard < evader
}

/// The evader's wheels: anything, or straight ahead, or a gentle curve.
fn evader_wheels() -> impl Strategy<Value = (f64, f64)> {
    prop_oneof![
        (-0.5f64..0.5, -0.5f64..0.5),
        (0.0f64..0.5).prop_map(|v| (v, v)),
        (0.3f64..0.5, -0.05f64..0.05).prop_map(|(v, d)| (v - d, v + d)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// Pursuers chase, the evader wanders or runs for the gate: at every tick the outcome
    /// is what the referee's rules say of the poses, detection is booked at the first tick a
    /// pursuer had the evader within D, by the first such pursuer, with the sufficient
    /// condition of that tick; and the game ends by tick 500.
    #[test]
    fn the_referee_follows_its_rules(
        wide in any::<bool>(),
        (x, y, heading) in (0.3f64..4.5, 1.1f64..2.5, -PI..PI),
        chasers in prop::array::uniform3(any::<bool>()),
        runner in any::<bool>(),
        evader in prop::collection::vec((evader_wheels(), 1u32..60), 1..10),
    ) {
        let text = if wide {
            WIDE_GATE_TOML.replace("[evader]", "[game]\ntimeout = 5.0\n[evader]")
        } else {
            PAPER_TOML.replace("timeout = 120.0", "timeout = 5.0")
        };
        let fixed = format!("start = {{ x = {x:?}, y = {y:?}, heading = {heading:?} }}");
        let scenario = Scenario::from_toml(&text.replace("start = \"random\"", &fixed));
        let Ok(scenario) = scenario else { return Ok(()) };
        let Ok(mut world) = World::new(scenario, 0) else { return Ok(()) };
        let params = world.scenario().params;
        let mut plan = evader.iter().flat_map(|&(w, n)| std::iter::repeat_n(w, n as usize));
        while world.outcome() == Outcome::Running {
            let poses = *world.poses();
            let target = position(&poses[0]);
            let mut wheels = [None; N_ROBOTS];
            wheels[0] = Some(if runner {
                // Straight for a point beyond the gate's middle.
                let arena = world.arena();
                let axis = arena.gate_axis();
                let out = (arena.o1 + arena.o2) / 2.0 + Vec2::new(axis.y, -axis.x);
                chase(&poses[0], out, params.max_speed, params.axle)
            } else {
                plan.next().unwrap_or((0.5, 0.5))
            });
            for i in 1..N_ROBOTS {
                if chasers[i - 1] {
                    wheels[i] = Some(chase(&poses[i], target, params.max_speed, params.axle));
                }
            }
            let detected_before = world.bookkeeping().detection_tick;
            let frame = step(&mut world, wheels).expect("a running game returns a frame");
            prop_assert_eq!(world.outcome(), referee(&world));
            prop_assert_eq!(frame.outcome, world.outcome().code());
            // Detection, from the poses of the frame's tick.
            let within = (1..N_ROBOTS).find(|&i| {
                let d = ((frame.poses[i][0] - frame.poses[0][0]).powi(2) + (frame.poses[i][1] - frame.poses[0][1]).powi(2)).sqrt();
                d <= params.sensing_range
            });
            let book = world.bookkeeping();
            match (detected_before, within) {
                (Some(_), _) => prop_assert_eq!(book.detection_tick, detected_before),
                (None, None) => prop_assert_eq!(book.detection_tick, None),
                (None, Some(i)) => {
                    prop_assert_eq!(book.detection_tick, Some(frame.tick));
                    prop_assert_eq!(book.detector, Some(i as u8));
                    prop_assert_eq!(book.sufficient_condition, Some(sufficient(&world, &frame.poses, i)));
                }
            }
            if world.outcome() != Outcome::Running {
                prop_assert_eq!(book.end_tick, Some(world.tick()));
            }
        }
        prop_assert!(world.tick() <= 500);
        assert_frozen(&mut world);
    }
}
