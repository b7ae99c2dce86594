//! A game as Foxglove messages: the topics, their schemas and the JSON of each message, built
//! tick by tick from poses, phase, roles and outcome. The MCAP export ([`crate::mcap_export`])
//! feeds it every recorded frame; the live server ([`crate::live`]) feeds it the ground truth it
//! samples. Both therefore show the same scene.
//!
//! Topics (see docs/foxglove.md):
//! - `/room` (`foxglove.SceneUpdate`, once; live, with every `/robots`): the polygon as a line loop, the gate in amber;
//! - `/robots` (`foxglove.SceneUpdate`): per robot a body cylinder, a heading arrow, the sensing
//!   circle of radius D and a label, each frame-locked to the robot's frame; sent at the start,
//!   whenever a role changes, and every [`ROBOTS_PERIOD_S`] so a viewer that seeks finds them;
//! - `/tf` (`foxglove.FrameTransforms`, every tick): `world → <robot>`;
//! - `/trajectory/<robot>` (`foxglove.PosesInFrame`, every [`TRAJECTORY_PERIOD_S`] and at the
//!   end): the path so far, thinned (see [`PathThinner`]);
//! - `/events` (`foxglove.Log`): the start, phase changes, the first detection, faults (an agent
//!   whose command did not arrive) and the outcome;
//! - `/game/state` (`pegsim.GameState`, every tick): tick, time, phase, roles, outcome,
//!   pursuer–evader separations and distances travelled since the pursuit began, for plots.
//!
//! Log times are game time: tick × dt, in nanoseconds. Robot frames are named as robots are
//! everywhere else: `evader`, `p1`, `p2`, `p3`. Numbers are rounded to a micrometre (or 10⁻⁶
//! for unit quaternions) so that a file stays small; a viewer needs no more.
//!
//! This is display code: it uses std's `sin`/`cos`, never feeding a game.
#![allow(clippy::disallowed_methods)]

use std::borrow::Cow;

use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{AgentId, Outcome, Phase, N_PURSUERS, N_ROBOTS};
use serde_json::Value;

mod msg;

use crate::export::{outcome_name, phase_name};

/// How often `/robots` is sent again though nothing changed, game seconds.
pub const ROBOTS_PERIOD_S: f64 = 1.0;
/// How often each `/trajectory/<robot>` is sent, game seconds.
pub const TRAJECTORY_PERIOD_S: f64 = 1.0;
/// Points on the sensing circle's line loop.
const CIRCLE_POINTS: usize = 48;
/// Height of a robot's body cylinder, metres (robots are discs; this only makes them visible).
const BODY_HEIGHT_M: f64 = 0.08;

/// A message schema: its name, encoding and text (embedded verbatim in files and sent to live
/// clients).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SchemaDef {
    /// Schema name, e.g. `foxglove.SceneUpdate`.
    pub name: &'static str,
    /// Always `jsonschema`.
    pub encoding: &'static str,
    /// The JSON schema text.
    pub text: &'static str,
}

/// Vendored from the npm package `@foxglove/schemas` 2.1.0 (see schemas/foxglove/NOTICE.md).
pub const SCENE_UPDATE: SchemaDef = SchemaDef {
    name: "foxglove.SceneUpdate",
    encoding: "jsonschema",
    text: include_str!("../../schemas/foxglove/SceneUpdate.json"),
};
/// Vendored from `@foxglove/schemas` 2.1.0.
pub const FRAME_TRANSFORMS: SchemaDef = SchemaDef {
    name: "foxglove.FrameTransforms",
    encoding: "jsonschema",
    text: include_str!("../../schemas/foxglove/FrameTransforms.json"),
};
/// Vendored from `@foxglove/schemas` 2.1.0.
pub const POSES_IN_FRAME: SchemaDef = SchemaDef {
    name: "foxglove.PosesInFrame",
    encoding: "jsonschema",
    text: include_str!("../../schemas/foxglove/PosesInFrame.json"),
};
/// Vendored from `@foxglove/schemas` 2.1.0.
pub const LOG: SchemaDef = SchemaDef {
    name: "foxglove.Log",
    encoding: "jsonschema",
    text: include_str!("../../schemas/foxglove/Log.json"),
};
/// pegsim's own: the game's state for plots.
pub const GAME_STATE: SchemaDef = SchemaDef {
    name: "pegsim.GameState",
    encoding: "jsonschema",
    text: include_str!("../../schemas/pegsim/GameState.json"),
};

/// One of the scene's topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `/room`.
    Room,
    /// `/robots`.
    Robots,
    /// `/tf`.
    Tf,
    /// `/trajectory/<robot>` by robot index.
    Trajectory(usize),
    /// `/events`.
    Events,
    /// `/game/state`.
    GameState,
}

impl Topic {
    /// Every topic, in the order channels are declared.
    pub const ALL: [Topic; 5 + N_ROBOTS] = [
        Topic::Room,
        Topic::Robots,
        Topic::Tf,
        Topic::Trajectory(0),
        Topic::Trajectory(1),
        Topic::Trajectory(2),
        Topic::Trajectory(3),
        Topic::Events,
        Topic::GameState,
    ];

    /// The topic's name.
    pub fn name(self) -> Cow<'static, str> {
        match self {
            Topic::Room => "/room".into(),
            Topic::Robots => "/robots".into(),
            Topic::Tf => "/tf".into(),
            Topic::Trajectory(i) => format!("/trajectory/{}", robot_name(i)).into(),
            Topic::Events => "/events".into(),
            Topic::GameState => "/game/state".into(),
        }
    }

    /// The schema of the topic's messages (all JSON-encoded).
    pub fn schema(self) -> SchemaDef {
        match self {
            Topic::Room | Topic::Robots => SCENE_UPDATE,
            Topic::Tf => FRAME_TRANSFORMS,
            Topic::Trajectory(_) => POSES_IN_FRAME,
            Topic::Events => LOG,
            Topic::GameState => GAME_STATE,
        }
    }

    /// Position in [`Topic::ALL`].
    pub fn index(self) -> usize {
        match self {
            Topic::Room => 0,
            Topic::Robots => 1,
            Topic::Tf => 2,
            Topic::Trajectory(i) => 3 + i.min(N_ROBOTS - 1),
            Topic::Events => 3 + N_ROBOTS,
            Topic::GameState => 4 + N_ROBOTS,
        }
    }
}

/// Frame name of robot `index` (`evader`, `p1`…); an index no robot has is named `robot<i>`.
fn robot_name(index: usize) -> String {
    AgentId::from_index(index).map_or_else(|| format!("robot{index}"), AgentId::name)
}

/// One message: its topic, log time (ns of game time) and JSON bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// Topic.
    pub topic: Topic,
    /// Game time, nanoseconds.
    pub log_time_ns: u64,
    /// The message as JSON.
    pub data: Vec<u8>,
}

/// What the scene needs of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInfo {
    /// Room vertices, counter-clockwise.
    pub vertices: Vec<[f64; 2]>,
    /// Gate ends.
    pub gate: [[f64; 2]; 2],
    /// Robot body radius r.
    pub radius: f64,
    /// Sensing range D.
    pub sensing_range: f64,
    /// Control step, seconds.
    pub dt: f64,
}

impl SceneInfo {
    /// The scene of `scenario`.
    pub fn of(scenario: &Scenario) -> SceneInfo {
        SceneInfo {
            vertices: scenario.vertices.clone(),
            gate: scenario.gate,
            radius: scenario.params.radius,
            sensing_range: scenario.params.sensing_range,
            dt: scenario.params.dt,
        }
    }
}

/// The state of one tick, as a recording frame or ground truth carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickState {
    /// Tick k.
    pub tick: u64,
    /// Poses `[x, y, heading]` by robot index.
    pub poses: [[f64; 3]; N_ROBOTS],
    /// Phase code.
    pub phase: u8,
    /// Role codes of P1..P3.
    pub roles: [u8; N_PURSUERS],
    /// Outcome code (after the tick).
    pub outcome: u8,
    /// Whose command arrived for this tick, when known (recordings know, ground truth not).
    pub commanded: Option<[bool; N_ROBOTS]>,
    /// Distance travelled per robot since the pursuit began, when the source has it (ground
    /// truth does); `None` lets the stream add it up from the poses it sees.
    pub pursuit_distances: Option<[f64; N_ROBOTS]>,
}

/// Keeps a path's points where they matter: the first, then one whenever the robot has moved
/// [`PathThinner::MAX_STEP_M`] or turned [`PathThinner::MAX_TURN_RAD`] since the last kept
/// (and at least [`PathThinner::MIN_STEP_M`]), and always the latest. Straight lanes cost a
/// point every 25 cm, arcs one every few degrees.
#[derive(Debug, Clone, Default)]
pub struct PathThinner {
    kept: Vec<[f64; 3]>,
    latest: Option<[f64; 3]>,
}

impl PathThinner {
    /// A point this far from the last kept one is always kept, metres.
    pub const MAX_STEP_M: f64 = 0.25;
    /// A turn this large since the last kept point keeps the point, radians (about 5°).
    pub const MAX_TURN_RAD: f64 = 0.09;
    /// Nothing nearer than this to the last kept point is kept, metres.
    pub const MIN_STEP_M: f64 = 0.02;

    /// Offer the next pose.
    pub fn push(&mut self, pose: [f64; 3]) {
        if !pose.iter().all(|v| v.is_finite()) {
            return;
        }
        self.latest = Some(pose);
        let Some(last) = self.kept.last() else {
            self.kept.push(pose);
            return;
        };
        let step = (pose[0] - last[0]).hypot(pose[1] - last[1]);
        let turn = angle_between(pose[2], last[2]);
        if step >= Self::MAX_STEP_M || (step >= Self::MIN_STEP_M && turn >= Self::MAX_TURN_RAD) {
            self.kept.push(pose);
        }
    }

    /// The thinned path, ending at the latest pose.
    pub fn points(&self) -> Vec<[f64; 3]> {
        let mut points = self.kept.clone();
        if let Some(latest) = self.latest {
            if points.last() != Some(&latest) {
                points.push(latest);
            }
        }
        points
    }
}

/// |a − b| wrapped to [0, π].
fn angle_between(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

/// Builds the messages of a game tick by tick.
#[derive(Debug)]
pub struct SceneStream {
    info: SceneInfo,
    previous: Option<TickState>,
    detected: bool,
    robots_sent_at: Option<f64>,
    trajectory_sent_at: Option<f64>,
    paths: [PathThinner; N_ROBOTS],
    travelled: [f64; N_ROBOTS],
    /// Send `/room` again with every `/robots` (live: a viewer may connect at any time).
    repeat_room: bool,
}

impl SceneStream {
    /// A stream for a game in `info`'s room.
    pub fn new(info: SceneInfo) -> SceneStream {
        SceneStream {
            info,
            previous: None,
            detected: false,
            robots_sent_at: None,
            trajectory_sent_at: None,
            paths: Default::default(),
            travelled: [0.0; N_ROBOTS],
            repeat_room: false,
        }
    }

    /// A stream for a live viewer: `/room` is sent again with every `/robots`, since a viewer
    /// that connects mid-game gets no earlier message.
    pub fn live(info: SceneInfo) -> SceneStream {
        SceneStream {
            repeat_room: true,
            ..SceneStream::new(info)
        }
    }

    /// Game time of tick `tick`, nanoseconds (tick × dt).
    pub fn log_time_ns(&self, tick: u64) -> u64 {
        let ns = tick as f64 * self.info.dt * 1e9;
        if ns.is_finite() && ns >= 0.0 {
            ns.round() as u64
        } else {
            0
        }
    }

    /// Append the messages of tick `state` to `out`. Ticks must come in increasing order (a
    /// live stream may skip some).
    pub fn tick(&mut self, state: &TickState, out: &mut Vec<Message>) {
        let t_ns = self.log_time_ns(state.tick);
        let t = state.tick as f64 * self.info.dt;
        let mut put = |topic: Topic, value: Value| {
            out.push(Message {
                topic,
                log_time_ns: t_ns,
                data: value.to_string().into_bytes(),
            })
        };
        let previous = self.previous;
        if previous.is_none() {
            put(Topic::Room, msg::room(&self.info, t_ns));
            put(
                Topic::Events,
                msg::log(
                    t_ns,
                    msg::LOG_INFO,
                    format!(
                        "game starts at tick {}: phase {}",
                        state.tick,
                        phase_name(state.phase)
                    ),
                ),
            );
        }
        let roles_changed = previous.is_none_or(|p| p.roles != state.roles);
        let robots_due = self
            .robots_sent_at
            .is_none_or(|at| t - at >= ROBOTS_PERIOD_S - 1e-9);
        if roles_changed || robots_due {
            if self.repeat_room && previous.is_some() {
                put(Topic::Room, msg::room(&self.info, t_ns));
            }
            put(Topic::Robots, msg::robots(&self.info, t_ns, &state.roles));
            self.robots_sent_at = Some(t);
        }
        put(Topic::Tf, msg::transforms(t_ns, &state.poses));

        for event in self.events(previous.as_ref(), state) {
            put(Topic::Events, event);
        }

        if let Some(p) = &previous {
            if p.phase != Phase::Sweep.code() {
                for (i, d) in self.travelled.iter_mut().enumerate() {
                    let step = (state.poses[i][0] - p.poses[i][0])
                        .hypot(state.poses[i][1] - p.poses[i][1]);
                    if step.is_finite() {
                        *d += step;
                    }
                }
            }
        }
        let pursuit = state.pursuit_distances.unwrap_or(self.travelled);
        put(Topic::GameState, msg::game_state(state, t, &pursuit));

        for (path, pose) in self.paths.iter_mut().zip(&state.poses) {
            path.push(*pose);
        }
        let trajectory_due = self
            .trajectory_sent_at
            .is_none_or(|at| t - at >= TRAJECTORY_PERIOD_S - 1e-9);
        let over = state.outcome != Outcome::Running.code();
        if trajectory_due || over {
            for (i, path) in self.paths.iter().enumerate() {
                put(
                    Topic::Trajectory(i),
                    msg::poses_in_frame(t_ns, &path.points()),
                );
            }
            self.trajectory_sent_at = Some(t);
        }
        self.previous = Some(*state);
    }

    /// Log entries for what changed from `previous` to `state`.
    fn events(&mut self, previous: Option<&TickState>, state: &TickState) -> Vec<Value> {
        let t_ns = self.log_time_ns(state.tick);
        let t = state.tick as f64 * self.info.dt;
        let mut events = Vec::new();
        if let Some(p) = previous {
            if p.phase != state.phase {
                events.push(msg::log(
                    t_ns,
                    msg::LOG_INFO,
                    format!(
                        "phase {} → {} at tick {} (t = {t:.2} s)",
                        phase_name(p.phase),
                        phase_name(state.phase),
                        state.tick
                    ),
                ));
            }
        }
        if !self.detected {
            let [ex, ey, _] = state.poses[0];
            let seen = (1..N_ROBOTS)
                .map(|i| (i, (state.poses[i][0] - ex).hypot(state.poses[i][1] - ey)))
                .filter(|&(_, d)| d <= self.info.sensing_range)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, d)) = seen {
                self.detected = true;
                events.push(msg::log(
                    t_ns,
                    msg::LOG_INFO,
                    format!(
                        "first detection: {} has the evader within D at {d:.3} m, tick {} (t = {t:.2} s)",
                        robot_name(i),
                        state.tick
                    ),
                ));
            }
        }
        if let Some(commanded) = state.commanded {
            let before = previous
                .and_then(|p| p.commanded)
                .unwrap_or([true; N_ROBOTS]);
            for (i, (&now, &was)) in commanded.iter().zip(&before).enumerate() {
                if now != was {
                    let (level, what) = if now {
                        (msg::LOG_INFO, "commands again")
                    } else {
                        (msg::LOG_WARNING, "sent no command (fault)")
                    };
                    events.push(msg::log(
                        t_ns,
                        level,
                        format!("{} {what} at tick {}", robot_name(i), state.tick),
                    ));
                }
            }
        }
        let outcome_changed = previous.map_or(state.outcome, |p| p.outcome) != state.outcome
            || (previous.is_none() && state.outcome != Outcome::Running.code());
        if outcome_changed {
            let level = if state.outcome == Outcome::Captured.code() {
                msg::LOG_INFO
            } else {
                msg::LOG_WARNING
            };
            events.push(msg::log(
                t_ns,
                level,
                format!(
                    "game over: {} after tick {} (t = {t:.2} s)",
                    outcome_name(state.outcome),
                    state.tick
                ),
            ));
        }
        events
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_geometry::LoadScenario;

    fn state(tick: u64, x: f64) -> TickState {
        TickState {
            tick,
            poses: [
                [x, 1.0, 0.0],
                [0.5, 0.1, 1.0],
                [1.0, 0.1, 1.0],
                [1.5, 0.1, 1.0],
            ],
            phase: 0,
            roles: [0; 3],
            outcome: 0,
            commanded: Some([true; 4]),
            pursuit_distances: None,
        }
    }

    fn info() -> SceneInfo {
        SceneInfo::of(&Scenario::paper())
    }

    #[test]
    fn topics_have_distinct_names_and_indices() {
        for (i, t) in Topic::ALL.iter().enumerate() {
            assert_eq!(t.index(), i);
        }
        let mut names: Vec<_> = Topic::ALL.iter().map(|t| t.name()).collect();
        names.dedup();
        assert_eq!(names.len(), Topic::ALL.len());
        assert_eq!(Topic::Trajectory(2).name(), "/trajectory/p2");
    }

    #[test]
    fn first_tick_sends_room_robots_and_a_start_event_then_only_the_per_tick_topics() {
        let mut stream = SceneStream::new(info());
        let mut out = Vec::new();
        stream.tick(&state(0, 3.0), &mut out);
        let topics: Vec<Topic> = out.iter().map(|m| m.topic).collect();
        for t in [
            Topic::Room,
            Topic::Robots,
            Topic::Tf,
            Topic::Events,
            Topic::GameState,
        ] {
            assert!(topics.contains(&t), "{t:?} missing from {topics:?}");
        }
        out.clear();
        stream.tick(&state(1, 3.001), &mut out);
        let topics: Vec<Topic> = out.iter().map(|m| m.topic).collect();
        assert_eq!(topics, vec![Topic::Tf, Topic::GameState]);
        assert_eq!(out[0].log_time_ns, 10_000_000);
    }

    #[test]
    fn detection_fault_and_outcome_are_logged_once() {
        let mut stream = SceneStream::new(info());
        let mut out = Vec::new();
        stream.tick(&state(0, 3.0), &mut out);
        let mut near = state(1, 1.2);
        near.commanded = Some([true, true, false, true]);
        stream.tick(&near, &mut out);
        let mut over = state(2, 1.2);
        over.outcome = Outcome::Captured.code();
        stream.tick(&over, &mut out);
        let texts: Vec<String> = out
            .iter()
            .filter(|m| m.topic == Topic::Events)
            .map(|m| String::from_utf8_lossy(&m.data).into_owned())
            .collect();
        assert_eq!(texts.len(), 5, "{texts:#?}");
        assert!(texts[1].contains("first detection: p2"), "{}", texts[1]);
        assert!(texts[2].contains("p2 sent no command"), "{}", texts[2]);
        assert!(texts[3].contains("p2 commands again"), "{}", texts[3]);
        assert!(texts[4].contains("game over: captured"), "{}", texts[4]);
    }

    #[test]
    fn thinner_keeps_corners_and_the_latest_pose_and_drops_the_straight_run() {
        let mut path = PathThinner::default();
        for k in 0..=100 {
            path.push([k as f64 * 0.01, 0.0, 0.0]); // 1 m straight east
        }
        for k in 1..=100 {
            path.push([1.0, k as f64 * 0.01, std::f64::consts::FRAC_PI_2]); // then north
        }
        let points = path.points();
        assert!(points.len() < 15, "{}", points.len());
        assert_eq!(points.first(), Some(&[0.0, 0.0, 0.0]));
        assert_eq!(
            points.last(),
            Some(&[1.0, 1.0, std::f64::consts::FRAC_PI_2])
        );
        assert!(points.iter().any(|p| p[0] == 1.0 && p[1] <= 0.03));
    }
}
