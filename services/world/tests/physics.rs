//! Physics of the world: wheel commands are sanitised and counted, refused commands leave the
//! robot where it was, no robot ends a tick inside a wall (the evader only through the gate),
//! a robot driven into a wall stops there while its heading still turns, and the distance
//! bookkeeping adds up. A twin world stepped without frames (`World::advance`, as batches
//! play) and observing into a reused buffer (`World::observe_into`) plays the same game.
//!
//! Over 600 lines on purpose: every physics property sets up its own robot and wall next to the
//! shared builders at the top; split, the builders would be copied into each file.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]

use pegsim_geometry::LoadScenario;
use pegsim_geometry::{v2, wrap_angle, Vec2};
use pegsim_interfaces::scenario::{Scenario, ScenarioError, PAPER_TOML};
use pegsim_interfaces::{
    AgentId, Observation, Outcome, Pose, WheelCommand, MEMORY_BYTES, N_ROBOTS, PROTOCOL_VERSION,
};
use pegsim_world::{Frame, World};
use proptest::prelude::*;

/// A triangle room with the gate at its acute corner O1 = (0, 0): θ1 = atan(5/2), θ2 = 0.
const TRIANGLE_TOML: &str = r#"name = "triangle"
[environment]
vertices = [[0.0, 0.0], [6.0, 0.0], [2.0, 5.0]]
gate = [[0.0, 0.0], [1.5, 0.0]]
[evader]
start = "random"
"#;

/// The paper's room with a 3 m gate mid-edge, wide enough for the evader to pass between the
/// pursuers' starts, and the evader starting in front of it.
const WIDE_GATE_TOML: &str = r#"name = "wide gate"
[environment]
vertices = [[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]]
gate = [[1.0, 0.0], [4.0, 0.0]]
[evader]
start = { x = 2.0, y = 1.2, heading = -1.5707963267948966 }
"#;

/// Slack of the world's wall test (`arena.rs`): a robot may end a tick this far inside r.
const SLACK: f64 = 1e-9;

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml(text).expect("test scenario is valid")
}

/// `text` (which must say `start = "random"`) with the evader's start fixed.
fn with_evader(text: &str, x: f64, y: f64, heading: f64) -> Scenario {
    let fixed = format!("start = {{ x = {x:?}, y = {y:?}, heading = {heading:?} }}");
    scenario(&text.replace("start = \"random\"", &fixed))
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

/// Commands for this tick: `wheels[i]` for robot i, `None` for no command.
fn commands(
    world: &World,
    wheels: [Option<(f64, f64)>; N_ROBOTS],
) -> [Option<WheelCommand>; N_ROBOTS] {
    let mut out = [None; N_ROBOTS];
    for (i, w) in wheels.iter().enumerate() {
        out[i] = w.map(|(l, r)| command(world, i, l, r));
    }
    out
}

fn position(p: &Pose) -> Vec2 {
    v2(p.position())
}

/// (b): every robot at least r − slack from every wall; the evader may be closer to the gate's
/// wall only inside the gate corridor, and is not checked once it has escaped.
fn assert_clear_of_walls(world: &World) {
    let arena = world.arena();
    let r = arena.radius;
    for (i, pose) in world.poses().iter().enumerate() {
        let p = position(pose);
        assert!(
            p.x.is_finite() && p.y.is_finite() && pose.heading.is_finite(),
            "robot {i} at {pose:?}"
        );
        if i == 0 && world.outcome() == Outcome::Escaped {
            continue;
        }
        if i == 0 && arena.in_gate_corridor(p) {
            for e in (0..arena.room.len()).filter(|&e| e != arena.gate_edge) {
                let c = arena.room.edge_distance(e, p);
                assert!(
                    c >= r - SLACK,
                    "evader in the corridor at {p:?} is {c} from wall {e}"
                );
            }
            continue;
        }
        let c = arena.room.clearance(p);
        assert!(
            c >= r - SLACK,
            "robot {i} at {p:?} (tick {}) has clearance {c} < r = {r}",
            world.tick()
        );
    }
}

/// How a random command is (mis)addressed.
#[derive(Debug, Clone, Copy)]
enum Header {
    /// No command at all: the robot stops.
    Missing,
    /// A command for this tick, this robot, this protocol.
    Good,
    /// Off by `1 + k` ticks (either way).
    WrongTick(u8),
    /// Claims to be another robot (or none).
    WrongAgent(u8),
    /// Another protocol version.
    WrongVersion(u8),
}

#[derive(Debug, Clone, Copy)]
struct Order {
    header: Header,
    left: f64,
    right: f64,
}

fn wheel() -> impl Strategy<Value = f64> {
    prop_oneof![
        10 => -0.5f64..0.5,
        3 => -3.0f64..3.0,
        1 => Just(0.5),
        1 => Just(-0.5),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-f64::MAX),
        1 => Just(0.5000000000000001),
    ]
}

fn header() -> impl Strategy<Value = Header> {
    prop_oneof![
        1 => Just(Header::Missing),
        12 => Just(Header::Good),
        1 => any::<u8>().prop_map(Header::WrongTick),
        1 => any::<u8>().prop_map(Header::WrongAgent),
        1 => any::<u8>().prop_map(Header::WrongVersion),
    ]
}

/// Wheel pairs: any two speeds, or straight ahead (so that robots get far, to the walls and the
/// gate), or a gentle curve.
fn wheels() -> impl Strategy<Value = (f64, f64)> {
    prop_oneof![
        2 => (wheel(), wheel()),
        2 => wheel().prop_map(|w| (w, w)),
        1 => Just((0.5, 0.5)),
        1 => (-0.5f64..0.5, -0.05f64..0.05).prop_map(|(v, d)| (v - d, v + d)),
    ]
}

fn order() -> impl Strategy<Value = Order> {
    (header(), wheels()).prop_map(|(header, (left, right))| Order {
        header,
        left,
        right,
    })
}

/// Segments of play: the same four orders held for 1..120 ticks.
fn segments() -> impl Strategy<Value = Vec<([Order; N_ROBOTS], u32)>> {
    prop::collection::vec((prop::array::uniform4(order()), 1u32..120), 1..12)
}

/// The command an order makes at this tick, and whether the world must accept it.
fn make(world: &World, index: usize, order: &Order) -> (Option<WheelCommand>, bool) {
    let mut cmd = command(world, index, order.left, order.right);
    match order.header {
        Header::Missing => return (None, false),
        Header::Good => return (Some(cmd), true),
        Header::WrongTick(k) => {
            let off = 1 + u64::from(k);
            cmd.tick = if k % 2 == 0 {
                cmd.tick + off
            } else {
                cmd.tick.wrapping_sub(off)
            };
        }
        Header::WrongAgent(k) => {
            let other = k as usize % (N_ROBOTS + 2);
            cmd.agent = if other == index {
                (index + 1) as u8
            } else {
                other as u8
            };
        }
        Header::WrongVersion(k) => cmd.version = PROTOCOL_VERSION.wrapping_add(1 + u32::from(k)),
    }
    (Some(cmd), false)
}

fn sanitised_ok(commanded: f64, applied: f64, max: f64) -> bool {
    if applied.is_nan() || applied.abs() > max {
        return false;
    }
    // NaN counts as 0; everything else, infinities included, is clamped to ±Vmax.
    if commanded.is_nan() {
        applied == 0.0
    } else {
        applied == commanded.clamp(-max, max)
    }
}

/// Play `segments` (at most `max_ticks` ticks) and check every tick.
fn play_and_check(
    mut world: World,
    segments: &[([Order; N_ROBOTS], u32)],
    max_ticks: u64,
) -> Result<(), TestCaseError> {
    let params = world.scenario().params;
    let max = params.max_speed;
    let mut clamped = 0u64;
    let mut refused = 0u64;
    // Stepped without frames; observes into one buffer that starts as garbage and then holds
    // the previous agent's observation.
    let mut twin = world.clone();
    let mut reused = Observation {
        agent: 9,
        variant: 7,
        gate_visible: 3,
        memory: [0xab; MEMORY_BYTES],
        ..Observation::default()
    };
    assert_clear_of_walls(&world);
    'play: for (orders, duration) in segments {
        for _ in 0..*duration {
            if world.tick() >= max_ticks || world.outcome() != Outcome::Running {
                break 'play;
            }
            let before = *world.poses();
            let distances_before = world.bookkeeping().total_distances;
            let mut cmds = [None; N_ROBOTS];
            let mut accepted = [false; N_ROBOTS];
            for i in 0..N_ROBOTS {
                let (cmd, ok) = make(&world, i, &orders[i]);
                cmds[i] = cmd;
                accepted[i] = ok;
                if cmd.is_some() && !ok {
                    refused += 1;
                }
                let over = |w: f64| !w.is_finite() || w.abs() > max;
                if ok && (over(orders[i].left) || over(orders[i].right)) {
                    clamped += 1;
                }
            }
            for agent in AgentId::ALL {
                twin.observe_into(agent, &mut reused);
                prop_assert_eq!(reused, world.observe(agent));
            }
            prop_assert!(twin.advance(&cmds));
            let tick = world.tick();
            let frame: Frame = world.step(&cmds).expect("a running game returns a frame");
            prop_assert_eq!(frame.tick, tick);
            prop_assert_eq!(world.tick(), tick + 1);
            prop_assert_eq!(frame.commanded, accepted);
            prop_assert_eq!(frame.poses, before.map(|p| [p.x, p.y, p.heading]));
            // (a) applied wheel speeds.
            for i in 0..N_ROBOTS {
                let [l, r] = frame.wheels[i];
                if accepted[i] {
                    prop_assert!(
                        sanitised_ok(orders[i].left, l, max),
                        "robot {} left {} -> {}",
                        i,
                        orders[i].left,
                        l
                    );
                    prop_assert!(
                        sanitised_ok(orders[i].right, r, max),
                        "robot {} right {} -> {}",
                        i,
                        orders[i].right,
                        r
                    );
                } else {
                    prop_assert_eq!(frame.wheels[i], [0.0, 0.0]);
                }
                prop_assert_eq!(
                    world.observe(AgentId::from_index(i).expect("index")).wheels,
                    frame.wheels[i]
                );
            }
            // (c), (d): the counters match ours exactly.
            prop_assert_eq!(world.bookkeeping().clamped_commands, clamped);
            prop_assert_eq!(world.bookkeeping().refused_commands, refused);
            // (b) walls.
            assert_clear_of_walls(&world);
            let after = *world.poses();
            for i in 0..N_ROBOTS {
                let [l, r] = frame.wheels[i];
                // (d) a robot without an accepted command does not move or turn.
                if !accepted[i] {
                    prop_assert_eq!(after[i], before[i]);
                }
                // (e) the heading integrates fully, wall or no wall.
                let turned = wrap_angle(before[i].heading + (r - l) / params.axle * params.dt);
                prop_assert!(
                    wrap_angle(after[i].heading - turned).abs() < 1e-9,
                    "robot {} heading {} -> {}, expected {}",
                    i,
                    before[i].heading,
                    after[i].heading,
                    turned
                );
                // (f) the distance booked lies between the chord and the full arc.
                let booked = world.bookkeeping().total_distances[i] - distances_before[i];
                let chord = (position(&after[i]) - position(&before[i])).norm();
                let arc = ((l + r) / 2.0).abs() * params.dt;
                prop_assert!(
                    booked >= chord - 1e-12 && booked <= arc + 1e-12,
                    "robot {} booked {} chord {} arc {}",
                    i,
                    booked,
                    chord,
                    arc
                );
            }
        }
    }
    prop_assert_eq!(twin.trajectory_hash(), world.trajectory_hash());
    prop_assert_eq!(twin.poses(), world.poses());
    prop_assert_eq!(twin.bookkeeping(), world.bookkeeping());
    prop_assert_eq!(twin.outcome(), world.outcome());
    if world.outcome() != Outcome::Running {
        prop_assert!(!twin.advance(&commands(&twin, [Some((0.5, 0.5)); N_ROBOTS])));
        let frozen = (*world.poses(), world.bookkeeping().clone(), world.tick());
        let cmds = commands(&world, [Some((0.5, 0.5)); N_ROBOTS]);
        prop_assert!(world.step(&cmds).is_none());
        prop_assert_eq!(
            (*world.poses(), world.bookkeeping().clone(), world.tick()),
            frozen
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_commands_in_the_paper_room(seed in any::<u64>(), segments in segments()) {
        let world = World::new(Scenario::paper(), seed).expect("paper world");
        play_and_check(world, &segments, 300)?;
    }

    #[test]
    fn random_commands_in_a_triangle_room(seed in any::<u64>(), segments in segments()) {
        let world = World::new(scenario(TRIANGLE_TOML), seed).expect("triangle world");
        play_and_check(world, &segments, 300)?;
    }

    /// The evader starts in front of a wide gate, so that random play often takes it into the
    /// gate corridor, and sometimes out.
    #[test]
    fn random_commands_near_a_wide_gate(
        approach in (0.3f64..0.5, -0.03f64..0.03, 150u32..320, prop::array::uniform3(order())),
        segments in segments(),
    ) {
        let world = World::new(scenario(WIDE_GATE_TOML), 0).expect("wide gate world");
        // First the evader heads for the gate (it starts facing it), then anything goes.
        let (v, d, ticks, pursuers) = approach;
        let evader = Order { header: Header::Good, left: v - d, right: v + d };
        let mut all = vec![([evader, pursuers[0], pursuers[1], pursuers[2]], ticks)];
        all.extend(segments);
        play_and_check(world, &all, 500)?;
    }
}

#[test]
fn pursuer_starts_are_clear_of_the_walls() {
    for text in [PAPER_TOML, TRIANGLE_TOML, WIDE_GATE_TOML] {
        let world = World::new(scenario(text), 7).expect("world");
        assert_clear_of_walls(&world);
    }
}

/// Every kind of misaddressed command is refused and counted, and changes nothing: not the
/// pose, not the wheels, not the memory, not the role.
#[test]
fn misaddressed_commands_are_refused_and_the_robot_stays() {
    let mut world = World::new(Scenario::paper(), 3).expect("world");
    // Everyone moving first, so that a refused command has something to stop.
    for _ in 0..5 {
        world
            .step(&commands(&world, [Some((0.3, 0.4)); N_ROBOTS]))
            .expect("frame");
    }
    type Spoil = fn(WheelCommand, usize) -> WheelCommand;
    let spoilers: [Spoil; 7] = [
        |c, _| WheelCommand {
            tick: c.tick + 1,
            ..c
        },
        |c, _| WheelCommand {
            tick: c.tick - 1,
            ..c
        },
        |c, _| WheelCommand {
            tick: u64::MAX,
            ..c
        },
        |c, i| WheelCommand {
            agent: ((i + 1) % N_ROBOTS) as u8,
            ..c
        },
        |c, _| WheelCommand { agent: 200, ..c },
        |c, _| WheelCommand {
            version: PROTOCOL_VERSION + 1,
            ..c
        },
        |c, _| WheelCommand { version: 0, ..c },
    ];
    let mut refused = 0;
    for index in 0..N_ROBOTS {
        let agent = AgentId::from_index(index).expect("index");
        for spoil in spoilers {
            let mut cmd = spoil(command(&world, index, 0.5, 0.5), index);
            cmd.memory[0] = 0xAB;
            cmd.role = 2;
            let memory_before = world.observe(agent).memory;
            let before = world.poses()[index];
            let mut cmds = commands(&world, [Some((0.2, 0.25)); N_ROBOTS]);
            cmds[index] = Some(cmd);
            let frame = world.step(&cmds).expect("frame");
            refused += 1;
            assert_eq!(world.bookkeeping().refused_commands, refused, "{cmd:?}");
            assert!(!frame.commanded[index]);
            assert_eq!(frame.wheels[index], [0.0, 0.0]);
            assert_eq!(
                world.poses()[index],
                before,
                "a refused command moved robot {index}"
            );
            assert_eq!(world.observe(agent).memory, memory_before);
            if index > 0 {
                assert_eq!(frame.roles[index - 1], 0);
            }
            // The others, whose commands were good, were accepted.
            for other in (0..N_ROBOTS).filter(|&o| o != index) {
                assert!(frame.commanded[other]);
            }
        }
    }
    assert_eq!(world.bookkeeping().clamped_commands, 0);
}

/// Drive robot `index` with constant wheels for `ticks` ticks, the others standing still.
fn drive(world: &mut World, index: usize, left: f64, right: f64, ticks: u32) {
    for _ in 0..ticks {
        let mut wheels = [None; N_ROBOTS];
        wheels[index] = Some((left, right));
        world
            .step(&commands(world, wheels))
            .expect("the game goes on");
    }
}

/// (e) Straight into a wall: the robot stops with its body touching it and stays there; the
/// distance booked is the distance it actually covered; turning while pressed into the wall
/// still turns the heading by the full ω·dt every tick, and spinning in place does not move it.
#[test]
fn a_robot_driven_into_a_wall_stops_there_and_still_turns() {
    let mut world = World::new(with_evader(PAPER_TOML, 3.0, 2.75, 0.0), 0).expect("world");
    let r = world.arena().radius;
    let room = world.arena().room.clone();
    // 3.4 m to the wall x = 6.5 − r at 0.005 m a tick: 680 ticks, then 60 more into the wall.
    drive(&mut world, 0, 0.5, 0.5, 740);
    let p = world.poses()[0];
    // Within the world's slack (1e-9) of touching.
    assert!(
        (room.clearance(position(&p)) - r).abs() < 2e-9,
        "stopped at {p:?}"
    );
    assert!((p.x - 6.4).abs() < 2e-9 && (p.y - 2.75).abs() < 1e-12 && p.heading == 0.0);
    assert!((world.bookkeeping().total_distances[0] - 3.4).abs() < 2e-9);
    drive(&mut world, 0, 0.5, 0.5, 20);
    let q = world.poses()[0];
    assert!(
        (q.x - p.x).abs() < 1e-12 && q.y == p.y,
        "pressing on does not move it: {p:?} -> {q:?}"
    );
    assert!((world.bookkeeping().total_distances[0] - 3.4).abs() < 2e-9);

    // Spin in place at the wall: ω = 1.0 / 0.2 = 5 rad/s.
    let dt = world.scenario().params.dt;
    let axle = world.scenario().params.axle;
    for _ in 0..10 {
        let before = world.poses()[0];
        drive(&mut world, 0, -0.5, 0.5, 1);
        let after = world.poses()[0];
        assert_eq!((after.x, after.y), (before.x, before.y));
        assert!(wrap_angle(after.heading - before.heading - 1.0 / axle * dt).abs() < 1e-12);
    }
    // Back to heading 0 and into the wall along a right-turning arc: the heading still turns.
    drive(&mut world, 0, 0.5, -0.5, 10);
    assert!(world.poses()[0].heading.abs() < 1e-12);
    for _ in 0..50 {
        let before = world.poses()[0];
        drive(&mut world, 0, 0.5, 0.4, 1);
        let after = world.poses()[0];
        assert!(wrap_angle(after.heading - before.heading + 0.1 / axle * dt).abs() < 1e-12);
        assert!(room.clearance(position(&after)) >= r - SLACK);
        assert!(after.x <= 6.4 + SLACK);
    }
}

/// Turn robot `index` in place to `heading`, in `ticks` ticks.
fn turn_to(world: &mut World, index: usize, heading: f64, ticks: u32) {
    let params = world.scenario().params;
    let turn = wrap_angle(heading - world.poses()[index].heading);
    // ω = 2w / L, and ω · ticks · dt = turn.
    let w = turn * params.axle / (2.0 * f64::from(ticks) * params.dt);
    assert!(w.abs() <= params.max_speed, "turn too fast");
    drive(world, index, -w, w, ticks);
    assert!(wrap_angle(world.poses()[index].heading - heading).abs() < 1e-9);
}

/// (e) A pursuer driven into the slanted wall of the triangle stops with clearance r from it,
/// then down onto the floor, then along the floor into the corner at O1, where it ends r from
/// both walls.
#[test]
fn a_pursuer_stops_at_a_slanted_wall_and_in_a_corner() {
    let mut world = World::new(scenario(TRIANGLE_TOML), 1).expect("world");
    let r = world.arena().radius;
    let room = world.arena().room.clone();
    let (floor, slanted) = (0, 2);
    // P1 starts at (0.25, 0.1), 0.195 m from the slanted wall (θ1 ≈ 68°), heading 5θ1/6 away
    // from it; heading 1.9 rad it meets the wall after about 0.15 m.
    turn_to(&mut world, 1, 1.9, 60);
    drive(&mut world, 1, 0.5, 0.5, 300);
    let p = position(&world.poses()[1]);
    assert!(
        (room.edge_distance(slanted, p) - r).abs() < 2e-9,
        "stopped at {p:?}"
    );
    assert!(p.y > 0.2, "it got there: {p:?}");

    turn_to(&mut world, 1, -std::f64::consts::FRAC_PI_2, 60);
    drive(&mut world, 1, 0.5, 0.5, 200);
    let q = position(&world.poses()[1]);
    assert!(
        (room.edge_distance(floor, q) - r).abs() < 2e-9,
        "stopped at {q:?}"
    );
    assert!((q.x - p.x).abs() < 1e-9, "straight down: {p:?} -> {q:?}");

    turn_to(&mut world, 1, std::f64::consts::PI, 60);
    drive(&mut world, 1, 0.5, 0.5, 200);
    let c = position(&world.poses()[1]);
    assert!(
        (room.edge_distance(floor, c) - r).abs() < 2e-9,
        "corner {c:?}"
    );
    assert!(
        (room.edge_distance(slanted, c) - r).abs() < 2e-9,
        "corner {c:?}"
    );
    assert!((room.clearance(c) - r).abs() < 2e-9);
}

/// (f) Full speed straight ahead in open space for n ticks: n·dt·Vmax, to the last digits; and
/// none of it counts for the pursuit phase, which has not begun.
#[test]
fn distance_at_full_speed_is_n_dt_vmax() {
    let mut world = World::new(with_evader(PAPER_TOML, 3.0, 3.0, 0.7), 0).expect("world");
    let params = world.scenario().params;
    let n = 250;
    let start = world.poses()[0];
    for _ in 0..n {
        let v = params.max_speed;
        world
            .step(&commands(
                &world,
                [Some((v, v)), Some((v, v)), None, Some((-v, -v))],
            ))
            .expect("frame");
    }
    let expected = f64::from(n) * params.dt * params.max_speed;
    let book = world.bookkeeping();
    assert!(
        (book.total_distances[0] - expected).abs() < 1e-12,
        "{}",
        book.total_distances[0]
    );
    assert!(
        (book.total_distances[1] - expected).abs() < 1e-12,
        "{}",
        book.total_distances[1]
    );
    assert_eq!(book.total_distances[2], 0.0);
    // P3 backs away from its heading into the room (heading 15°, backwards: down-left into the
    // floor): it is stopped at once by the gate's wall.
    assert!(
        book.total_distances[3] < 1e-7,
        "{}",
        book.total_distances[3]
    );
    assert_eq!(book.distances, [0.0; N_ROBOTS]);
    assert_eq!(book.detection_tick, None);
    let end = world.poses()[0];
    let moved = (position(&end) - position(&start)).norm();
    assert!((moved - expected).abs() < 1e-9);
    assert!((end.x - start.x - expected * 0.7f64.cos()).abs() < 1e-9);
}

/// Eq. 2 puts the pursuers on the gate; next to a corner gate that is short, or at an acute
/// corner, a start would lie closer than r to the neighbouring wall (a robot that could never
/// move) or outside the room. Such a scenario is refused, naming the gate and the pursuer.
#[test]
fn a_gate_whose_pursuer_starts_would_touch_a_wall_is_refused() {
    let short_gate = PAPER_TOML.replace(
        "gate = [[0.0, 0.0], [1.0, 0.0]]",
        "gate = [[0.0, 0.0], [0.3, 0.0]]",
    );
    let acute = r#"
[environment]
vertices = [[0.0, 0.0], [6.0, 0.0], [6.0, 1.0]]
gate = [[3.0, 0.5], [0.0, 0.0]]
[evader]
start = "random"
"#;
    for (text, who) in [(short_gate.as_str(), "P1"), (acute, "P3")] {
        match Scenario::from_toml(text) {
            Err(ScenarioError::Invalid { field, reason }) => {
                assert_eq!(field, "environment.gate");
                assert!(reason.contains(who), "{reason}");
            }
            other => panic!("expected a refusal naming {who}, got {other:?}"),
        }
    }
    // Every start of an accepted scenario is clear of the walls, and can move.
    let mut world = World::new(scenario(PAPER_TOML), 0).expect("world");
    assert_clear_of_walls(&world);
    let before = world.poses()[1];
    drive(&mut world, 1, 0.5, 0.5, 20);
    let moved = (position(&world.poses()[1]) - position(&before)).norm();
    assert!(moved > 0.09, "P1 moved {moved} m from {before:?}");
}

/// A step along a nearly straight arc (ω just above the 1e-12 rad/s at which `arc_point`
/// switches to its straight-line formula) must cover v·dt, like a straight one. The arc
/// formula `x + v/ω · (sin(θ + ωt) − sin θ)` cancels catastrophically there: the radius v/ω is
/// ~3e11 m, and the robot moves about 1 % too far or too short, sideways too.
#[test]
fn nearly_straight_steps_are_as_long_as_the_wheels_allow() {
    for heading in [0.3, 1.0, 2.5] {
        let mut world = World::new(with_evader(PAPER_TOML, 3.0, 2.0, heading), 0).expect("world");
        let params = world.scenario().params;
        // ω = (right − left) / L = 1.5e-12 rad/s at v = 0.4 m/s.
        let d = 1.5e-12 * params.axle / 2.0;
        let start = world.poses()[0];
        drive(&mut world, 0, 0.4 - d, 0.4 + d, 1);
        let end = world.poses()[0];
        let step = 0.4 * params.dt;
        let moved = position(&end) - position(&start);
        let along = Vec2::new(heading.cos(), heading.sin());
        assert!(
            (moved.dot(&along) - step).abs() < 1e-12,
            "heading {heading}: moved {moved:?}, {} along, not {step}",
            moved.dot(&along)
        );
        assert!(
            moved.dot(&Vec2::new(-along.y, along.x)).abs() < 1e-12,
            "heading {heading}: sideways {moved:?}"
        );
    }
}
