//! Sensing: what every observation reports, checked against ground truth. Robots within D and
//! only those; beams that hit the boundary within D and report NO_HIT only when it lies beyond;
//! the part of the gate within D; the gate's a-priori knowledge for pursuers only; the memory
//! block of the agent's last accepted command.
//!
//! Over 600 lines on purpose: each sensing property builds its own small world around the
//! shared fixtures at the top; split by concern, those fixtures would be copied or hidden.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]

use pegsim_geometry::LoadScenario;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, FRAC_PI_8, PI, TAU};

use pegsim_geometry::{closest_on_segment, cross, unit, v2, Vec2};
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{
    AgentId, GateKnowledge, Observation, Outcome, SeenRobot, WheelCommand, MEMORY_BYTES, NO_HIT,
    N_BEAMS, N_ROBOTS, PROTOCOL_VERSION,
};
use pegsim_world::{pursuer_starts, World};
use proptest::prelude::*;

/// The rooms, each with `start = "random"` and a `{D}` placeholder for the sensing range.
const ROOMS: [&str; 3] = [
    // The paper's room, gate at the corner O1 = (0, 0): θ1 = π/2, θ2 = 0.
    r#"[environment]
vertices = [[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]]
gate = [[0.0, 0.0], [1.0, 0.0]]
[robots]
sensing_range = {D}
[evader]
start = "random"
"#,
    // A triangle, gate at its acute corner O1 = (0, 0): θ1 = atan(5/2), θ2 = 0.
    r#"[environment]
vertices = [[0.0, 0.0], [6.0, 0.0], [2.0, 5.0]]
gate = [[0.0, 0.0], [1.5, 0.0]]
[robots]
sensing_range = {D}
[evader]
start = "random"
"#,
    // A pentagon, gate in the middle of a slanted edge: θ1 = π, θ2 = 0.
    r#"[environment]
vertices = [[0.0, 0.0], [5.0, 0.0], [6.0, 3.0], [2.5, 5.0], [-1.0, 3.0]]
gate = [[5.8, 2.4], [5.2, 0.6]]
[robots]
sensing_range = {D}
[evader]
start = "random"
"#,
];

fn room(which: usize, d: f64) -> Scenario {
    Scenario::from_toml(&ROOMS[which].replace("{D}", &format!("{d:?}")))
        .expect("test room is valid")
}

fn with_evader(s: &Scenario, x: f64, y: f64, heading: f64) -> Option<Scenario> {
    let fixed = format!("start = {{ x = {x:?}, y = {y:?}, heading = {heading:?} }}");
    let text = s.to_toml().replace("start = \"random\"", &fixed);
    Scenario::from_toml(&text).ok()
}

fn paper_with_evader(x: f64, y: f64, heading: f64) -> Scenario {
    with_evader(&Scenario::paper(), x, y, heading).expect("valid start")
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

/// What each agent's next observation must echo and report from the last step.
#[derive(Debug, Clone, Copy)]
struct Expect {
    memory: [[u8; MEMORY_BYTES]; N_ROBOTS],
    wheels: [[f64; 2]; N_ROBOTS],
}

impl Default for Expect {
    fn default() -> Self {
        Expect {
            memory: [[0; MEMORY_BYTES]; N_ROBOTS],
            wheels: [[0.0; 2]; N_ROBOTS],
        }
    }
}

/// The part of segment o1–o2 within `d` of `p`, as distances from o1 along the gate.
fn gate_chord(o1: Vec2, o2: Vec2, p: Vec2, d: f64) -> Option<(f64, f64)> {
    let len = (o2 - o1).norm();
    let axis = (o2 - o1) / len;
    let foot = (p - o1).dot(&axis);
    let off = cross(axis, p - o1).abs();
    if off > d {
        return None;
    }
    let half = (d * d - off * off).sqrt();
    let (lo, hi) = ((foot - half).max(0.0), (foot + half).min(len));
    (lo <= hi).then_some((lo, hi))
}

/// Check every field of `agent`'s observation of the current tick against ground truth.
fn check(world: &World, agent: AgentId, expect: &Expect) -> Result<(), TestCaseError> {
    let obs: Observation = world.observe(agent);
    let me = agent.index();
    let scenario = world.scenario();
    let d = scenario.params.sensing_range;
    let arena = world.arena();
    let poses = world.poses();
    let here = v2(poses[me].position());

    prop_assert_eq!(obs.version, PROTOCOL_VERSION);
    prop_assert_eq!(obs.agent as usize, me);
    prop_assert_eq!(obs.tick, world.tick());
    prop_assert_eq!(obs.params, scenario.params);
    prop_assert_eq!(obs.pose, poses[me]);
    prop_assert_eq!(obs.game_over, u8::from(world.outcome() != Outcome::Running));
    prop_assert_eq!(obs.wheels, expect.wheels[me]);
    // Crash-only echo: the memory of the last command the world accepted from this agent.
    prop_assert!(
        obs.memory == expect.memory[me],
        "agent {} memory is not its last accepted block",
        me
    );

    // Robots: exactly those within D, each once, with its true pose; empty slots empty.
    let mut seen = [false; N_ROBOTS];
    for slot in &obs.robots {
        if slot.present == 0 {
            prop_assert_eq!(*slot, SeenRobot::default());
            continue;
        }
        prop_assert_eq!(slot.present, 1);
        let j = slot.index as usize;
        prop_assert!(
            j < N_ROBOTS && j != me && !seen[j],
            "agent {} slot {:?}",
            me,
            slot
        );
        seen[j] = true;
        prop_assert_eq!(slot.pose, poses[j]);
        prop_assert_eq!(slot.reserved, [0; 6]);
        let dist = (v2(poses[j].position()) - here).norm();
        prop_assert!(
            dist <= d,
            "agent {} sees robot {} at {} > D = {}",
            me,
            j,
            dist,
            d
        );
    }
    for j in (0..N_ROBOTS).filter(|&j| j != me) {
        let dist = (v2(poses[j].position()) - here).norm();
        prop_assert_eq!(
            seen[j],
            dist <= d,
            "agent {} robot {} at {} (D = {})",
            me,
            j,
            dist,
            d
        );
    }

    // Beams: only meaningful from inside the room (an escaped evader is out of the game).
    if arena.room.contains(here) {
        for i in 0..N_BEAMS {
            let dir = unit(poses[me].heading + TAU * i as f64 / N_BEAMS as f64);
            let range = obs.beams[i];
            let exact = arena.room.ray_cast(here, dir);
            if range == NO_HIT {
                prop_assert!(
                    exact > d,
                    "beam {} NO_HIT but the wall is {} away",
                    i,
                    exact
                );
                let far = here + dir * d;
                prop_assert!(
                    arena.room.clearance(far) >= -1e-12,
                    "beam {}: the point at D is outside",
                    i
                );
            } else {
                prop_assert!(
                    (0.0..=d).contains(&range),
                    "beam {} range {} (D = {})",
                    i,
                    range,
                    d
                );
                // The world rotates a precomputed ring instead of taking sin/cos per beam:
                // the same direction to the last few bits.
                prop_assert!(
                    (range - exact).abs() <= 1e-12 * (1.0 + exact),
                    "beam {} range {} vs exact {}",
                    i,
                    range,
                    exact
                );
                let hit = here + dir * range;
                prop_assert!(
                    arena.room.clearance(hit).abs() < 1e-9,
                    "beam {} hit {:?} is off the boundary",
                    i,
                    hit
                );
                // It is the first boundary crossing: a little further is outside.
                prop_assert!(
                    arena.room.clearance(hit + dir * 1e-6) < 0.0,
                    "beam {} stops short",
                    i
                );
            }
        }
    }

    // The gate: visible iff it comes within D; the part seen lies on it, within D.
    let (o1, o2) = (arena.o1, arena.o2);
    let gap = (closest_on_segment(here, o1, o2) - here).norm();
    if (gap - d).abs() > 1e-9 {
        prop_assert_eq!(
            obs.gate_visible == 1,
            gap <= d,
            "agent {} gate {} away (D = {})",
            me,
            gap,
            d
        );
    }
    if obs.gate_visible == 1 {
        let axis = (o2 - o1).normalize();
        for end in obs.gate_seen {
            let q = v2(end);
            prop_assert!(
                (closest_on_segment(q, o1, o2) - q).norm() < 1e-9,
                "{:?} is off the gate",
                q
            );
            prop_assert!((q - here).norm() <= d + 1e-9, "{:?} is beyond D", q);
        }
        if let Some((lo, hi)) = gate_chord(o1, o2, here, d) {
            prop_assert!(
                (v2(obs.gate_seen[0]) - (o1 + axis * lo)).norm() < 1e-7,
                "{:?} vs {}",
                obs.gate_seen,
                lo
            );
            prop_assert!(
                (v2(obs.gate_seen[1]) - (o1 + axis * hi)).norm() < 1e-7,
                "{:?} vs {}",
                obs.gate_seen,
                hi
            );
        }
    } else {
        prop_assert_eq!(obs.gate_visible, 0);
        prop_assert_eq!(obs.gate_seen, [[0.0; 2]; 2]);
    }

    // A-priori gate knowledge: pursuers only.
    match agent {
        AgentId::Evader => {
            prop_assert_eq!(obs.gate, GateKnowledge::default());
            prop_assert_eq!(obs.gate.known, 0);
            prop_assert_eq!(obs.variant, 0);
        }
        AgentId::Pursuer(_) => {
            let want = GateKnowledge {
                known: 1,
                reserved: [0; 7],
                o1: scenario.gate[0],
                o2: scenario.gate[1],
                theta1: scenario.theta1,
                theta2: scenario.theta2,
            };
            prop_assert_eq!(obs.gate, want);
            prop_assert_eq!(obs.variant, scenario.sweep.code());
        }
    }
    Ok(())
}

fn check_all(world: &World, expect: &Expect) -> Result<(), TestCaseError> {
    for agent in AgentId::ALL {
        check(world, agent, expect)?;
    }
    Ok(())
}

/// One robot's order for a stretch of ticks.
#[derive(Debug, Clone, Copy)]
struct Order {
    /// 0: no command; 1: a command for the wrong tick; 2..: a good command.
    send: u8,
    left: f64,
    right: f64,
    /// 0: an all-zero memory block; else a pattern that depends on it and the tick.
    memory: u8,
}

fn order() -> impl Strategy<Value = Order> {
    let wheels = prop_oneof![
        2 => (-0.5f64..0.5, -0.5f64..0.5),
        2 => (0.0f64..0.5).prop_map(|v| (v, v)),
        1 => (0.2f64..0.5, -0.05f64..0.05).prop_map(|(v, d)| (v - d, v + d)),
    ];
    (
        0u8..12,
        wheels,
        prop_oneof![1 => Just(0u8), 4 => any::<u8>()],
    )
        .prop_map(|(send, (left, right), memory)| Order {
            send,
            left,
            right,
            memory,
        })
}

fn memory_block(tag: u8, tick: u64, agent: usize) -> [u8; MEMORY_BYTES] {
    let mut m = [0; MEMORY_BYTES];
    if tag != 0 {
        m[..8].copy_from_slice(&tick.to_le_bytes());
        m[8] = agent as u8;
        m[(tag as usize * 7) % MEMORY_BYTES] = tag;
        if tag % 2 == 1 {
            m[MEMORY_BYTES - 1] = tag;
        }
    }
    m
}

/// Play the segments, checking all four observations before every step and after the last.
fn play(mut world: World, segments: &[([Order; N_ROBOTS], u32)]) -> Result<(), TestCaseError> {
    let max = world.scenario().params.max_speed;
    let mut expect = Expect::default();
    check_all(&world, &expect)?;
    'play: for (orders, ticks) in segments {
        for _ in 0..*ticks {
            if world.outcome() != Outcome::Running {
                break 'play;
            }
            let mut cmds = [None; N_ROBOTS];
            let mut next = expect;
            for (i, o) in orders.iter().enumerate() {
                next.wheels[i] = [0.0, 0.0];
                if o.send == 0 {
                    continue;
                }
                let mut cmd = command(&world, i, o.left, o.right);
                cmd.memory = memory_block(o.memory, world.tick(), i);
                if o.send == 1 {
                    cmd.tick += 1;
                } else {
                    next.memory[i] = cmd.memory;
                    next.wheels[i] = [o.left.clamp(-max, max), o.right.clamp(-max, max)];
                }
                cmds[i] = Some(cmd);
            }
            let frame = world.step(&cmds).expect("a running game returns a frame");
            expect = next;
            // The frame records the block each agent's next observation will echo, trimmed.
            for i in 0..N_ROBOTS {
                let used = expect.memory[i]
                    .iter()
                    .rposition(|&b| b != 0)
                    .map_or(0, |p| p + 1);
                prop_assert_eq!(&frame.memories[i][..], &expect.memory[i][..used]);
            }
            check_all(&world, &expect)?;
        }
    }
    Ok(())
}

fn segments() -> impl Strategy<Value = Vec<([Order; N_ROBOTS], u32)>> {
    prop::collection::vec((prop::array::uniform4(order()), 1u32..80), 1..8)
}

/// A start for the evader just beyond D of pursuer `k`, at angle `phi` from the gate axis, if
/// the scenario accepts it; otherwise the room's random start.
fn near_start(s: &Scenario, k: usize, phi: f64, extra: f64) -> Scenario {
    let starts = pursuer_starts(s);
    let o1 = v2(s.gate[0]);
    let axis = (v2(s.gate[1]) - o1).normalize();
    let inward = Vec2::new(-axis.y, axis.x);
    let p = v2(starts[k].position());
    let q = p + (axis * phi.cos() + inward * phi.sin()) * (s.params.sensing_range + extra);
    let facing = p - q;
    with_evader(s, q.x, q.y, facing.y.atan2(facing.x))
        .filter(|s| World::new(s.clone(), 0).is_ok())
        .unwrap_or_else(|| s.clone())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// The evader starts anywhere (random from the seed), robots drive about at random.
    #[test]
    fn observations_match_ground_truth(
        which in 0usize..ROOMS.len(),
        d in 0.5f64..2.5,
        seed in any::<u64>(),
        segments in segments(),
    ) {
        let world = World::new(room(which, d), seed).expect("world");
        play(world, &segments)?;
    }

    /// The evader starts just beyond D of a pursuer, facing it, so that robots come into and
    /// go out of view of each other, and of the gate.
    #[test]
    fn observations_match_ground_truth_near_the_pursuers(
        which in 0usize..ROOMS.len(),
        d in 0.5f64..2.0,
        k in 0usize..3,
        phi in 0.2f64..(PI - 0.2),
        extra in 0.0f64..0.2,
        segments in segments(),
    ) {
        let world = World::new(near_start(&room(which, d), k, phi, extra), 0).expect("world");
        play(world, &segments)?;
    }
}

fn seen_indices(obs: &Observation) -> Vec<u8> {
    obs.seen().map(|r| r.index).collect()
}

/// At the start the pursuers, 1/3 m apart on the gate, see each other; the evader, more than
/// D away, sees none and none sees it. Driving it straight at P2, it comes into view of P2 (and
/// P2 of it) at the first tick its centre is within D, no earlier.
#[test]
fn robots_come_into_view_at_distance_d() {
    let mut world = World::new(paper_with_evader(0.5, 1.2025, -FRAC_PI_2), 0).expect("world");
    assert_eq!(
        seen_indices(&world.observe(AgentId::Pursuer(1))),
        vec![2, 3]
    );
    assert_eq!(
        seen_indices(&world.observe(AgentId::Pursuer(2))),
        vec![1, 3]
    );
    assert_eq!(
        seen_indices(&world.observe(AgentId::Pursuer(3))),
        vec![1, 2]
    );
    // Distance to P2 at (0.5, 0.1) at tick k: 1.1025 − 0.005·k, first ≤ 1 at k = 21.
    for k in 0..=21 {
        assert_eq!(world.tick(), k);
        let evader = world.observe(AgentId::Evader);
        let p2 = world.observe(AgentId::Pursuer(2));
        if k < 21 {
            assert!(seen_indices(&evader).is_empty(), "tick {k}");
            assert_eq!(seen_indices(&p2), vec![1, 3], "tick {k}");
        } else {
            assert_eq!(seen_indices(&evader), vec![2]);
            assert_eq!(seen_indices(&p2), vec![0, 1, 3]);
            let slot = p2.seen().next().expect("evader slot");
            assert_eq!(slot.pose, world.poses()[0]);
        }
        world
            .step(&[Some(command(&world, 0, 0.5, 0.5)), None, None, None])
            .expect("frame");
    }
}

/// Beams of a robot 0.6 m above the floor facing down: straight down 0.6, down at ±π/8 and
/// ±π/4 the slant ranges, everything else beyond D.
#[test]
fn beams_by_hand() {
    let world = World::new(paper_with_evader(3.0, 0.6, -FRAC_PI_2), 0).expect("world");
    let obs = world.observe(AgentId::Evader);
    let near = [
        (0, 0.6),
        (1, 0.6 / FRAC_PI_8.cos()),
        (2, 0.6 / FRAC_PI_4.cos()),
        (14, 0.6 / FRAC_PI_4.cos()),
        (15, 0.6 / FRAC_PI_8.cos()),
    ];
    for i in 0..N_BEAMS {
        match near.iter().find(|(j, _)| *j == i) {
            Some((_, range)) => assert!(
                (obs.beams[i] - range).abs() < 1e-12,
                "beam {i}: {}",
                obs.beams[i]
            ),
            // Beam 3 at 3π/8 from straight down would hit the floor 0.6/cos(3π/8) = 1.57 away.
            None => assert_eq!(obs.beams[i], NO_HIT, "beam {i}"),
        }
    }
    assert_eq!(obs.gate_visible, 0, "the gate is 2 m away");
}

/// The gate as pursuers on it see it (all of it), and as an evader near its end sees it (a
/// piece), without knowing that it is the gate.
#[test]
fn gate_seen_by_hand() {
    let world = World::new(paper_with_evader(1.8, 0.5, 0.0), 0).expect("world");
    let p2 = world.observe(AgentId::Pursuer(2));
    assert_eq!(p2.gate_visible, 1);
    assert_eq!(p2.gate_seen, [[0.0, 0.0], [1.0, 0.0]]);
    let e = world.observe(AgentId::Evader);
    assert_eq!(e.gate_visible, 1);
    // Foot of the perpendicular at x = 1.8, 0.5 off: the disc meets y = 0 from 1.8 − √0.75.
    let from = 1.8 - 0.75f64.sqrt();
    assert!(
        (e.gate_seen[0][0] - from).abs() < 1e-12 && e.gate_seen[0][1] == 0.0,
        "{:?}",
        e.gate_seen
    );
    assert!(
        (e.gate_seen[1][0] - 1.0).abs() < 1e-12 && e.gate_seen[1][1] == 0.0,
        "{:?}",
        e.gate_seen
    );
    assert_eq!(e.gate, GateKnowledge::default());
}

/// Pursuers know the gate and its edge directions, in every room; the evader never does.
#[test]
fn gate_knowledge_by_hand() {
    let cases = [
        (0, [[0.0, 0.0], [1.0, 0.0]], FRAC_PI_2, 0.0),
        (1, [[0.0, 0.0], [1.5, 0.0]], 2.5f64.atan(), 0.0),
        // Given O2 first in the file; ordered the boundary's way.
        (2, [[5.2, 0.6], [5.8, 2.4]], PI, 0.0),
    ];
    for (which, gate, theta1, theta2) in cases {
        let world = World::new(room(which, 1.0), 5).expect("world");
        for agent in AgentId::ALL {
            let obs = world.observe(agent);
            if agent == AgentId::Evader {
                assert_eq!(obs.gate.known, 0);
                assert_eq!(obs.gate, GateKnowledge::default());
            } else {
                assert_eq!(obs.gate.known, 1);
                assert_eq!([obs.gate.o1, obs.gate.o2], gate, "room {which}");
                assert!(
                    (obs.gate.theta1 - theta1).abs() < 1e-12,
                    "room {which}: θ1 {}",
                    obs.gate.theta1
                );
                assert!(
                    (obs.gate.theta2 - theta2).abs() < 1e-12,
                    "room {which}: θ2 {}",
                    obs.gate.theta2
                );
            }
        }
    }
}

/// The memory block survives a crash: while an agent sends nothing, or sends commands the
/// world refuses, its observations keep echoing the block of its last accepted command.
#[test]
fn memory_is_the_last_accepted_block() {
    let mut world = World::new(Scenario::paper(), 11).expect("world");
    let agent = AgentId::Pursuer(2);
    assert_eq!(world.observe(agent).memory, [0; MEMORY_BYTES]);
    let mut first = command(&world, 2, 0.1, 0.1);
    first.memory[0] = 1;
    first.memory[MEMORY_BYTES - 1] = 2;
    world.step(&[None, None, Some(first), None]).expect("frame");
    assert_eq!(world.observe(agent).memory, first.memory);
    // Crashed: nothing for five ticks.
    for _ in 0..5 {
        let frame = world.step(&[None; N_ROBOTS]).expect("frame");
        assert_eq!(frame.memories[2].len(), MEMORY_BYTES);
        assert_eq!(world.observe(agent).memory, first.memory);
    }
    // Restarted, but confused: a stale tick and a foreign agent number are refused.
    let mut stale = command(&world, 2, 0.1, 0.1);
    stale.tick -= 1;
    stale.memory = [9; MEMORY_BYTES];
    let mut foreign = stale;
    foreign.tick += 1;
    foreign.agent = 1;
    for bad in [stale, foreign] {
        world.step(&[None, None, Some(bad), None]).expect("frame");
        assert_eq!(world.observe(agent).memory, first.memory);
    }
    // A good command with an all-zero block clears it.
    let cleared = command(&world, 2, 0.1, 0.1);
    let frame = world
        .step(&[None, None, Some(cleared), None])
        .expect("frame");
    assert!(frame.memories[2].is_empty());
    assert_eq!(world.observe(agent).memory, [0; MEMORY_BYTES]);
    // Nobody else's memory was touched.
    for other in [AgentId::Evader, AgentId::Pursuer(1), AgentId::Pursuer(3)] {
        assert_eq!(world.observe(other).memory, [0; MEMORY_BYTES]);
    }
}
