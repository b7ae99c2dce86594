//! pegsim-pursuer: sweep → pursuit → capture (paper Sec. 4), as a pure function.
//!
//! [`decide`] takes a pursuer's observation of tick k and the team state of tick k−1 and gives
//! its wheel command (with its new memory block) and its team message of tick k. Nothing else
//! survives between ticks: the memory travels through the world and comes back in the next
//! observation, so a pursuer restarted at any moment carries on (crash-only). No ground truth
//! is read: the evader is known from sightings within D, the walls from the range beams.
//!
//! Modules: [`frame`] (the gate's coordinates), [`estimate`] (the evader's track), [`team`]
//! (agreeing on phase and roles through the delayed channel), [`sweep`] (the two sweeps),
//! [`pursuit`] (follower, guard, encloser, capture geometry), [`baselines`] and [`voronoi`]
//! (the baseline strategies the scenario may name instead of the paper's).
//!
//! Which strategy a pursuer plays is the observation's `strategy` code (the scenario's
//! `[pursuers] strategy`, handed out by the world), so that every mode plays the same one.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod baselines;
pub mod estimate;
pub mod frame;
mod improved;
pub mod pursuit;
pub mod sweep;
pub mod team;
pub mod voronoi;

use pegsim_geometry::controller::wheel_speeds;
use pegsim_geometry::walls::{bound_velocity, lines_from_beams, outside, WallLine};
use pegsim_geometry::{v2, Vec2};
use pegsim_interfaces::codec::{decode_block, encode_block};
use pegsim_interfaces::scenario::{PursuerStrategy, SweepKind};
use pegsim_interfaces::{
    Observation, Phase, Role, TeamMessage, TeamState, WheelCommand, N_PURSUERS, PROTOCOL_VERSION,
};
use serde::{Deserialize, Serialize};

use crate::estimate::{EvaderEstimate, Sighting, Track};
use crate::frame::GateFrame;
use crate::pursuit::{
    enclosure_complete, follow, guard_point, heading_direction, intercept_point, towards, track,
    triangle_vertices, voronoi_exit, VERTEX_TOLERANCE,
};
use crate::sweep::{lanes_step, zigzag_step, LaneState, ZigZagShared};
use crate::team::{
    degraded_roles, detection_roles, merge_walls, Stage, Team, TeamPayload, TeamView,
};

/// Rule 4's margin beyond the body radius: within r + this of a known wall line, the part of a
/// wanted velocity into the wall is dropped.
pub const WALL_MARGIN: f64 = 0.05;

/// An evader slower than this fraction of Vmax counts as pinned (rule 3).
pub const PINNED_SPEED: f64 = 0.2;
/// A pinned evader must have been seen within this many ticks for the rule to apply.
pub const PINNED_MAX_AGE: u64 = 20;

/// A pursuer's memory, carried in its command's memory block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PursuerMemory {
    /// The team view this pursuer acts on.
    pub view: TeamView,
    /// Lane sweep state (default sweep).
    pub lanes: LaneState,
    /// Zig-zag state (paper sweep).
    pub zigzag: ZigZagShared,
    /// Wall lines known so far.
    pub walls: Vec<WallLine>,
    /// The evader's track.
    pub track: Track,
    /// Sub-stage of the encloser / guard.
    pub stage: Stage,
    /// Vertex held or headed for (1 or 2; 0 none).
    pub vertex: u8,
    /// Greedy baseline: the tick of the last sighting whose point this pursuer reached.
    pub greedy_reached: Option<u64>,
}

impl PursuerMemory {
    fn new(me: u8, d: f64) -> PursuerMemory {
        PursuerMemory {
            view: TeamView::default(),
            lanes: LaneState::new(me, d),
            zigzag: ZigZagShared::default(),
            walls: Vec::new(),
            track: Track::default(),
            stage: Stage::Hold,
            vertex: 0,
            greedy_reached: None,
        }
    }
}

/// The stage a role starts in.
fn initial_stage(role: Role) -> Stage {
    match role {
        Role::Encloser => Stage::Intercept,
        Role::Follower => Stage::Track,
        Role::Guard | Role::None => Stage::Hold,
    }
}

/// Everything one decision needs, decoded once.
struct Ctx<'a> {
    obs: &'a Observation,
    me: u8,
    here: Vec2,
    frame: GateFrame,
    team: &'a Team,
}

impl Ctx<'_> {
    fn d(&self) -> f64 {
        self.obs.params.sensing_range
    }
    fn speed(&self) -> f64 {
        self.obs.params.max_speed
    }
    /// Teammates' positions of the previous tick, and mine now.
    fn positions(&self) -> [Option<Vec2>; N_PURSUERS] {
        let mut out = [None; N_PURSUERS];
        for m in &self.team.mates {
            out[m.id as usize - 1] = Some(m.position);
        }
        out[self.me as usize - 1] = Some(self.here);
        out
    }
    /// Positions as the team state alone shows them (the same for every reader).
    fn shared_positions(&self) -> [Option<Vec2>; N_PURSUERS] {
        let mut out = [None; N_PURSUERS];
        for m in &self.team.mates {
            out[m.id as usize - 1] = Some(m.position);
        }
        out
    }
}

/// Adopt, then propose: the team view for this tick.
fn update_view(ctx: &Ctx, mem: &mut PursuerMemory, own: Option<Sighting>) {
    if let Some(best) = ctx.team.best_view() {
        if best.beats(&mem.view) {
            mem.view = best;
        }
    }
    let tick = ctx.obs.tick;
    let r = ctx.obs.params.radius;
    if mem.view.phase == Phase::Sweep {
        if own.is_some() {
            let mut positions = ctx.shared_positions();
            positions[ctx.me as usize - 1] = Some(ctx.here);
            for (i, alive) in ctx.team.alive.iter().enumerate() {
                if !alive {
                    positions[i] = None;
                }
            }
            mem.view = TeamView {
                phase: Phase::Pursuit,
                roles: detection_roles(ctx.me, &positions, &ctx.frame, r),
                epoch: mem.view.epoch + 1,
                proposer: ctx.me,
                detection_tick: tick,
            };
        }
        return;
    }
    if !ctx.team.valid {
        return;
    }
    let live = ctx.team.live();
    let Some(&lowest) = live.first() else {
        return;
    };
    let lost = (1..=N_PURSUERS as u8)
        .any(|id| mem.view.roles[id as usize - 1] != Role::None && !live.contains(&id));
    let shared_evader =
        ctx.team
            .shared_track()
            .estimate(ctx.team_tick(), ctx.obs.params.dt, ctx.speed());
    if lost {
        mem.view = TeamView {
            roles: degraded_roles(
                &mem.view.roles,
                &live,
                &ctx.shared_positions(),
                shared_evader.map(|e| e.position),
            ),
            epoch: mem.view.epoch + 1,
            proposer: lowest,
            ..mem.view
        };
        return;
    }
    if mem.view.phase == Phase::Pursuit && live.len() == N_PURSUERS {
        let positions = ctx.shared_positions();
        let (Some(e), Some(f)) = (shared_evader, mem.view.holder(Role::Follower)) else {
            return;
        };
        let Some(follower) = positions[f as usize - 1] else {
            return;
        };
        let others: Vec<Vec2> = (1..=N_PURSUERS as u8)
            .filter(|&id| id != f)
            .filter_map(|id| positions[id as usize - 1])
            .collect();
        if enclosure_complete(
            e.position,
            follower,
            &others,
            ctx.d(),
            &ctx.team.shared_walls(),
            r,
        ) {
            mem.view = TeamView {
                phase: Phase::Capture,
                epoch: mem.view.epoch + 1,
                proposer: lowest,
                ..mem.view
            };
        }
    }
}

impl Ctx<'_> {
    /// The tick the team state's messages were written at.
    fn team_tick(&self) -> u64 {
        self.obs.tick.saturating_sub(1)
    }
}

/// The wanted velocity in the pursuit phase, by role and stage.
fn pursuit_velocity(ctx: &Ctx, mem: &mut PursuerMemory, role: Role, e: &EvaderEstimate) -> Vec2 {
    let d = ctx.d();
    let speed = ctx.speed();
    let r = ctx.obs.params.radius;
    let positions = ctx.positions();
    let follower = mem
        .view
        .holder(Role::Follower)
        .and_then(|f| positions[f as usize - 1]);
    // Rule 3 already in the pursuit phase: an evader pinned against a wall or in a corner
    // (seen lately, barely moving) is closed in on by all but the guard, whose triangle may
    // never close there (a measured failure: teams stalled next to a cornered evader).
    if role != Role::Guard && e.age <= PINNED_MAX_AGE && e.velocity.norm() < PINNED_SPEED * speed {
        return towards(ctx.here, e.position, speed);
    }
    match role {
        Role::Follower | Role::None => follow(ctx.here, e, d, speed),
        Role::Guard => {
            let encloser_ready = match mem.view.holder(Role::Encloser) {
                Some(id) => ctx
                    .team
                    .mate(id)
                    .is_some_and(|m| m.payload.stage == Stage::Track),
                None => false,
            };
            if mem.stage == Stage::Hold && encloser_ready {
                mem.stage = Stage::Intercept;
            }
            if mem.stage == Stage::Hold {
                let (a, b) = ctx.frame.inner_ends(r);
                let c = if (a - e.position).norm() <= (b - e.position).norm() {
                    a
                } else {
                    b
                };
                let s = guard_point(ctx.here, e.position, c).unwrap_or(c);
                return pursuit::limit((s - ctx.here) * pursuit::TRACK_GAIN, speed);
            }
            // The last vertex: the one the encloser does not hold.
            let taken = mem
                .view
                .holder(Role::Encloser)
                .and_then(|id| ctx.team.mate(id))
                .map_or(0, |m| m.payload.vertex);
            mem.vertex = if taken == 1 { 2 } else { 1 };
            enclose(ctx, mem, e, follower)
        }
        Role::Encloser => {
            if mem.vertex == 0 {
                if let Some(f) = follower {
                    let v = triangle_vertices(e.position, f, d);
                    let inside: Vec<usize> =
                        (0..2).filter(|&i| !outside(&mem.walls, v[i], r)).collect();
                    let nearer = |i: usize, j: usize| {
                        if (v[i] - ctx.here).norm() <= (v[j] - ctx.here).norm() {
                            i
                        } else {
                            j
                        }
                    };
                    let pick = match inside.as_slice() {
                        [only] => *only,
                        _ => nearer(0, 1),
                    };
                    mem.vertex = pick as u8 + 1;
                }
            }
            enclose(ctx, mem, e, follower)
        }
    }
}

/// Intercept, then the vertex, then track it (Algorithm 4.3 and rule 1).
fn enclose(ctx: &Ctx, mem: &mut PursuerMemory, e: &EvaderEstimate, follower: Option<Vec2>) -> Vec2 {
    let d = ctx.d();
    let speed = ctx.speed();
    let margin = ctx.obs.params.radius;
    let Some(f) = follower else {
        return follow(ctx.here, e, d, speed);
    };
    let vertex = triangle_vertices(e.position, f, d)[(mem.vertex.max(1) - 1) as usize];
    if mem.stage == Stage::Intercept || mem.stage == Stage::Hold {
        mem.stage = Stage::Intercept;
        match intercept_point(ctx.here, e, d, &mem.walls, margin) {
            Some(p)
                if (p - ctx.here).norm() > 0.2 * d
                    && (vertex - ctx.here).norm() > (p - ctx.here).norm() =>
            {
                return towards(ctx.here, p, speed);
            }
            Some(_) => mem.stage = Stage::Vertex,
            None => {
                // Nothing reachable first yet: keep heading for the evader's front and retry.
                let front = e.position + heading_direction(e) * d;
                return towards(ctx.here, front, speed);
            }
        }
    }
    if (vertex - ctx.here).norm() <= VERTEX_TOLERANCE * d {
        mem.stage = Stage::Track;
    }
    track(ctx.here, vertex, e, speed)
}

/// Algorithm 4.4 with rule 3.
fn capture_velocity(ctx: &Ctx, mem: &PursuerMemory, e: &EvaderEstimate) -> Vec2 {
    let speed = ctx.speed();
    let r = ctx.obs.params.radius;
    let rush = towards(ctx.here, e.position, speed);
    if e.velocity.norm() < PINNED_SPEED * speed {
        return rush;
    }
    let positions = ctx.positions();
    let ids: Vec<u8> = (1..=N_PURSUERS as u8)
        .filter(|&id| positions[id as usize - 1].is_some())
        .collect();
    let points: Vec<Vec2> = ids
        .iter()
        .filter_map(|&id| positions[id as usize - 1])
        .collect();
    let Some((rendezvous, across)) = voronoi_exit(e.position, heading_direction(e), &points) else {
        return rush;
    };
    if outside(&mem.walls, rendezvous, r) {
        return rush;
    }
    let across = ids[across];
    let second = ids
        .iter()
        .copied()
        .filter(|&id| id != across)
        .min_by(|&a, &b| {
            let da = (points[ids.iter().position(|&x| x == a).unwrap_or(0)] - rendezvous).norm();
            let db = (points[ids.iter().position(|&x| x == b).unwrap_or(0)] - rendezvous).norm();
            da.total_cmp(&db).then(a.cmp(&b))
        });
    if ctx.me == across || Some(ctx.me) == second {
        towards(ctx.here, rendezvous, speed)
    } else {
        follow(ctx.here, e, ctx.d(), speed)
    }
}

/// The sweep the scenario names, one step.
fn sweep_velocity(ctx: &Ctx, mem: &mut PursuerMemory) -> Vec2 {
    let margin = ctx.obs.params.radius + WALL_MARGIN;
    match SweepKind::from_code(ctx.obs.variant) {
        SweepKind::Default => lanes_step(&mut mem.lanes, ctx.obs, &mem.walls, &ctx.frame, margin),
        SweepKind::Paper => zigzag_step(&mut mem.zigzag, ctx.me, ctx.obs, ctx.team, &ctx.frame),
    }
}

/// The paper's strategy (and the improved variant): adopt or propose the team view, then play
/// the phase and role it gives.
fn paper_velocity(ctx: &Ctx, mem: &mut PursuerMemory, own: Option<Sighting>) -> Vec2 {
    let obs = ctx.obs;
    let me = ctx.me;
    let before = mem.view.roles[me as usize - 1];
    update_view(ctx, mem, own);
    let role = mem.view.roles[me as usize - 1];
    if role != before {
        mem.stage = initial_stage(role);
        mem.vertex = 0;
    }
    let estimate = mem
        .track
        .estimate(obs.tick, obs.params.dt, obs.params.max_speed);
    let strategy = PursuerStrategy::from_code(obs.strategy);
    let improved = strategy == PursuerStrategy::Improved;
    let wanted = match (mem.view.phase, estimate) {
        (Phase::Sweep, _) | (_, None) => sweep_velocity(ctx, mem),
        (_, Some(e)) if improved => improved::velocity(ctx, mem, role, &e),
        (Phase::Pursuit, Some(e)) => pursuit_velocity(ctx, mem, role, &e),
        (Phase::Capture, Some(e)) => capture_velocity(ctx, mem, &e),
    };
    match (strategy, mem.view.phase, estimate) {
        (PursuerStrategy::PaperMatched, Phase::Pursuit | Phase::Capture, Some(e))
        | (PursuerStrategy::PaperMatchedCapture, Phase::Capture, Some(e)) => {
            matched_speed(wanted, &e)
        }
        _ => wanted,
    }
}

/// The speed-matching reading of Sec. 4.2-4.4 (`paper-matched`, `paper-matched-capture`):
/// "moves to the point (x_r, y_r) by satisfying |V_p| = |V_e|" — the pursuer is no faster than
/// the evader's estimated speed (its direction is the strategy's).
fn matched_speed(wanted: Vec2, e: &EvaderEstimate) -> Vec2 {
    pursuit::limit(wanted, e.velocity.norm())
}

/// A baseline strategy: no roles; the phase reported is the sweep until the team has seen the
/// evader, the pursuit after.
fn baseline_velocity(strategy: PursuerStrategy, ctx: &Ctx, mem: &mut PursuerMemory) -> Vec2 {
    let obs = ctx.obs;
    if mem.track.last.is_some() && mem.view.phase == Phase::Sweep {
        mem.view.phase = Phase::Pursuit;
        mem.view.detection_tick = obs.tick;
    }
    let estimate = mem
        .track
        .estimate(obs.tick, obs.params.dt, obs.params.max_speed);
    match strategy {
        PursuerStrategy::Voronoi => baselines::voronoi_velocity(obs),
        PursuerStrategy::GateGuard => {
            baselines::gate_guard_velocity(obs, &ctx.frame, estimate.as_ref())
        }
        _ => {
            let last_seen = mem.track.last.map(|s| (v2(s.position), s.tick));
            match baselines::greedy_velocity(obs, last_seen, &mut mem.greedy_reached) {
                Some(v) => v,
                None => sweep_velocity(ctx, mem),
            }
        }
    }
}

/// One control step of pursuer `obs.agent` (1..=3): its command and its team message.
pub fn decide(obs: &Observation, team_state: &TeamState) -> (WheelCommand, TeamMessage) {
    decide_with_team(obs, &Team::decode(team_state))
}

/// [`decide`] on a team state already decoded: every pursuer reads the same team state, so
/// whoever decides for all three (the in-process mode) decodes it once.
pub fn decide_with_team(obs: &Observation, team: &Team) -> (WheelCommand, TeamMessage) {
    let mut out = (WheelCommand::default(), TeamMessage::default());
    decide_into(obs, team, &mut out.0, &mut out.1);
    out
}

/// [`decide_with_team`] written over `cmd` and `msg`, every field of them (the in-process mode
/// keeps one command and one message per pursuer instead of moving 1.8 kB each tick).
pub fn decide_into(obs: &Observation, team: &Team, cmd: &mut WheelCommand, msg: &mut TeamMessage) {
    let me = obs.agent.clamp(1, N_PURSUERS as u8);
    let d = obs.params.sensing_range;
    let mut mem = match decode_block::<PursuerMemory>(&obs.memory) {
        Ok(Some(m)) if m.vertex <= team::MAX_VERTEX => m,
        Ok(Some(m)) => {
            tracing::warn!(
                tick = obs.tick,
                pursuer = me,
                vertex = m.vertex,
                "pursuer memory names a triangle vertex that does not exist; starting afresh"
            );
            PursuerMemory::new(me, d)
        }
        Ok(None) => PursuerMemory::new(me, d),
        Err(e) => {
            tracing::warn!(tick = obs.tick, pursuer = me, error = %e, "pursuer memory unreadable; starting afresh");
            PursuerMemory::new(me, d)
        }
    };
    let ctx = Ctx {
        obs,
        me,
        here: v2(obs.pose.position()),
        frame: GateFrame::new(&obs.gate),
        team,
    };

    merge_walls(&mut mem.walls, &lines_from_beams(obs));
    merge_walls(&mut mem.walls, &ctx.team.shared_walls());

    let own = obs.seen().find(|r| r.index == 0).map(|r| Sighting {
        position: r.pose.position(),
        heading: r.pose.heading,
        tick: obs.tick,
    });
    for m in &ctx.team.mates {
        for s in [m.payload.latest, m.payload.sighting].into_iter().flatten() {
            mem.track.add(s);
        }
    }
    if let Some(s) = own {
        mem.track.add(s);
    }

    let margin = obs.params.radius + WALL_MARGIN;
    let strategy = PursuerStrategy::from_code(obs.strategy);
    let wanted = match strategy {
        PursuerStrategy::Paper
        | PursuerStrategy::Improved
        | PursuerStrategy::PaperMatched
        | PursuerStrategy::PaperMatchedCapture => paper_velocity(&ctx, &mut mem, own),
        PursuerStrategy::Voronoi | PursuerStrategy::GateGuard | PursuerStrategy::Greedy => {
            baseline_velocity(strategy, &ctx, &mut mem)
        }
    };
    let role = mem.view.roles[me as usize - 1];
    let wanted = bound_velocity(wanted, ctx.here, &mem.walls, margin);
    let [left, right] = wheel_speeds(wanted, obs.pose.heading, &obs.params);

    cmd.version = PROTOCOL_VERSION;
    cmd.agent = me;
    cmd.phase = mem.view.phase.code();
    cmd.role = role.code();
    cmd.reserved = 0;
    cmd.tick = obs.tick;
    cmd.left = left;
    cmd.right = right;
    let payload = TeamPayload {
        view: mem.view,
        sighting: own,
        latest: mem.track.last,
        walls: mem.walls.clone(),
        stage: mem.stage,
        vertex: mem.vertex,
        zigzag: mem.zigzag,
    };
    msg.version = PROTOCOL_VERSION;
    msg.from = me;
    msg.reserved = [0; 3];
    msg.tick = obs.tick;
    msg.pose = obs.pose;
    if let Err(e) = encode_block(&payload, &mut msg.payload) {
        tracing::error!(pursuer = me, error = %e, "team payload does not fit its block");
    }
    if let Err(e) = encode_block(&mem, &mut cmd.memory) {
        tracing::error!(pursuer = me, error = %e, "pursuer memory does not fit its block");
    }
}
