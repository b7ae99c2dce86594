//! The default sweep's coverage, proven by test: with a motionless evader anywhere in the room
//! (on a grid of spacing 0.25 m, at least r from the walls), the pursuers detect it.
//!
//! Until the first detection the pursuers' paths do not depend on the evader (nothing they
//! sense shows it before it is within D), so one sweep played with the evader hidden from the
//! pursuers gives their paths, and a grid point is detected iff some pursuer passes within D of
//! it before the timeout. A sample of grid points is then played for real, with a motionless
//! evader standing there, to check that equivalence.

// Expected values and test inputs: std math is fine here; the game itself uses pegsim-math.
#![allow(clippy::disallowed_methods)]

use pegsim_coordinator::Coordinator;
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{FixedStart, Scenario, StartSpec};
use pegsim_interfaces::{
    AgentId, Outcome, SeenRobot, TeamState, WheelCommand, N_PURSUERS, N_ROBOTS, PROTOCOL_VERSION,
};
use pegsim_world::World;

const GRID: f64 = 0.25;

fn room(vertices: &str, gate: &str) -> String {
    format!("name = \"coverage\"\n[environment]\nvertices = {vertices}\ngate = {gate}\n")
}

/// Play with a motionless evader; `hide` removes it from the pursuers' observations.
/// Returns the world at the end and every pursuer position of every tick.
fn play_still(scenario: Scenario, hide: bool) -> (World, Vec<[f64; 2]>) {
    let mut world = World::new(scenario, 1).expect("world");
    let coordinator = Coordinator::new();
    let mut team = TeamState::default();
    let mut trail = Vec::new();
    while world.outcome() == Outcome::Running {
        let mut commands: [Option<WheelCommand>; N_ROBOTS] = [None; N_ROBOTS];
        commands[0] = Some(WheelCommand {
            version: PROTOCOL_VERSION,
            agent: 0,
            tick: world.tick(),
            ..WheelCommand::default()
        });
        let mut up = [None; N_PURSUERS];
        for p in 1..=N_PURSUERS {
            let mut obs = world.observe(AgentId::Pursuer(p as u8));
            if hide {
                for slot in obs.robots.iter_mut() {
                    if slot.index == 0 {
                        *slot = SeenRobot::default();
                    }
                }
            }
            trail.push(obs.pose.position());
            let (cmd, msg) = pegsim_pursuer::decide(&obs, &team);
            assert!(
                !hide || cmd.phase == pegsim_interfaces::Phase::Sweep.code(),
                "a hidden evader was detected"
            );
            commands[p] = Some(cmd);
            up[p - 1] = Some(msg);
        }
        team = coordinator.relay(world.tick(), &up);
        if world.step(&commands).is_none() {
            break;
        }
        if !hide && world.bookkeeping().detection_tick.is_some() {
            break;
        }
    }
    (world, trail)
}

/// Grid points at least r from every wall.
fn grid(scenario: &Scenario) -> Vec<[f64; 2]> {
    let room = pegsim_geometry::Polygon::new(&scenario.vertices);
    let (lo, hi) = room.bounds();
    let mut points = Vec::new();
    let mut x = lo.x;
    while x <= hi.x + 1e-9 {
        let mut y = lo.y;
        while y <= hi.y + 1e-9 {
            if room.clearance(pegsim_geometry::Vec2::new(x, y)) >= scenario.params.radius {
                points.push([x, y]);
            }
            y += GRID;
        }
        x += GRID;
    }
    points
}

fn with_evader_at(scenario: &Scenario, p: [f64; 2]) -> Scenario {
    let mut file = scenario.source.clone();
    file.evader.start = StartSpec::Fixed(FixedStart {
        x: p[0],
        y: p[1],
        heading: 0.0,
    });
    Scenario::from_file(file).expect("valid")
}

/// The pursuers' whole sweep path. A hidden evader can still be run into (a capture ends the
/// game), but the path does not depend on where it stands: so after each such end, stand it
/// where the path so far came nearest to never, and play again, until a game times out.
fn sweep_trail(name: &str, scenario: &Scenario, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let starts = pegsim_world::pursuer_starts(scenario);
    let d = scenario.params.sensing_range;
    let mut spot = points[points.len() / 2];
    for _ in 0..10 {
        let (world, trail) = play_still(with_evader_at(scenario, spot), true);
        if world.outcome() == Outcome::Timeout {
            return trail;
        }
        spot = points
            .iter()
            .copied()
            .filter(|p| starts.iter().all(|s| (s.x - p[0]).hypot(s.y - p[1]) >= d))
            .max_by(|a, b| {
                let far = |p: &[f64; 2]| {
                    trail
                        .iter()
                        .map(|q| (p[0] - q[0]).hypot(p[1] - q[1]))
                        .fold(f64::INFINITY, f64::min)
                };
                far(a).total_cmp(&far(b))
            })
            .expect("an admissible spot");
    }
    panic!("{name}: no hidden spot the sweep never runs into");
}

fn check_room(name: &str, text: &str) {
    let scenario = Scenario::from_toml(text).expect("valid room");
    let d = scenario.params.sensing_range;
    let points = grid(&scenario);
    let trail = sweep_trail(name, &scenario, &points);
    assert!(points.len() > 50, "{name}: grid too small");
    let missed: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| !trail.iter().any(|q| (p[0] - q[0]).hypot(p[1] - q[1]) <= d))
        .collect();
    assert!(
        missed.is_empty(),
        "{name}: {} of {} grid points never within D of a pursuer, e.g. {:?}",
        missed.len(),
        points.len(),
        &missed[..missed.len().min(8)]
    );

    // Confirm on real games: a motionless evader at every 17th admissible grid point is detected.
    let starts = pegsim_world::pursuer_starts(&scenario);
    let mut played = 0;
    for p in points.iter().step_by(17) {
        if starts.iter().any(|s| (s.x - p[0]).hypot(s.y - p[1]) < d) {
            continue;
        }
        let (world, _) = play_still(with_evader_at(&scenario, *p), false);
        assert!(
            world.bookkeeping().detection_tick.is_some(),
            "{name}: motionless evader at {p:?} not detected"
        );
        played += 1;
    }
    assert!(played >= 3, "{name}: too few confirmation games");
}

#[test]
fn default_sweep_covers_the_paper_room() {
    check_room(
        "paper",
        &room("[[0,0],[6.5,0],[6.5,5.5],[0,5.5]]", "[[0,0],[1,0]]"),
    );
}

#[test]
fn default_sweep_covers_a_triangle() {
    check_room(
        "triangle",
        &room("[[0,0],[7,0],[3,6]]", "[[2.5,0],[3.5,0]]"),
    );
}

#[test]
fn default_sweep_covers_a_hexagon() {
    // Regular hexagon of circumradius 3.5 round (3.5, 3.5); the gate mid-way on the bottom edge.
    let c = 3.5;
    let r = 3.5;
    let vertices: Vec<String> = (0..6)
        .map(|k| {
            let a = std::f64::consts::PI / 3.0 * k as f64 - std::f64::consts::PI * 2.0 / 3.0;
            format!("[{:.12},{:.12}]", c + r * a.cos(), c + r * a.sin())
        })
        .collect();
    let y = c - r * (std::f64::consts::PI / 3.0).sin();
    let gate = format!("[[{:.12},{y:.12}],[{:.12},{y:.12}]]", c - 0.5, c + 0.5);
    check_room(
        "hexagon",
        &room(&format!("[{}]", vertices.join(",")), &gate),
    );
}

#[test]
fn default_sweep_covers_a_long_thin_room() {
    // 3 m wide (≤ 6D), 12 m long, the gate on a short edge.
    check_room(
        "long thin",
        &room("[[0,0],[3,0],[3,12],[0,12]]", "[[1,0],[2,0]]"),
    );
}
