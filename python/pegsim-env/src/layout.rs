//! The observation as a learner sees it: the fields of the process protocol's `Observation`
//! (docs/protocol.md, docs/layouts.md) as one flat `f64` vector, in a documented order.
//!
//! [`FIELDS`] is the one table of that order: the Python side builds its `gymnasium.spaces.Dict`
//! from it, `pegsim_env.layout.flatten` turns a `pegsim_agent.Observation` (the one a robot
//! process decodes from shared memory) into the same vector, and a test checks the two agree on
//! every field. Left out, each for a reason: `version` (the protocol's constant), `seed` (a
//! 64-bit integer no `f64` holds exactly; a learner draws its randomness from the env's own
//! generator), `memory` (a crash-only process's 1 KiB block: a learner keeps its state in
//! Python), the `reserved` padding, and `sensor_bytes` / `sent_ns` (transport benchmark fields
//! the game never reads).

use pegsim_interfaces::world_to_agent::MAX_ROOM_VERTICES;
use pegsim_interfaces::{Observation, N_BEAMS, N_ROBOTS};

/// (name, number of `f64`s), in the order they are written. Nested structs are flattened in
/// their field order: `params` = radius, axle, max_speed, sensing_range, dt, capture_epsilon;
/// `pose` = x, y, heading; `robots` = 3 × (present, index, x, y, heading); `gate_seen` = the
/// two ends' x, y; `gate` = known, o1 x, y, o2 x, y, theta1, theta2; `room` = known, count,
/// then 32 × (x, y).
pub const FIELDS: [(&str, usize); 15] = [
    ("agent", 1),
    ("game_over", 1),
    ("variant", 1),
    ("strategy", 1),
    ("tick", 1),
    ("time", 1),
    ("params", 6),
    ("pose", 3),
    ("wheels", 2),
    ("robots", (N_ROBOTS - 1) * 5),
    ("beams", N_BEAMS),
    ("gate_visible", 1),
    ("gate_seen", 4),
    ("gate", 7),
    ("room", 2 + 2 * MAX_ROOM_VERTICES),
];

/// Length of the flat vector.
pub const LEN: usize = {
    let mut n = 0;
    let mut i = 0;
    while i < FIELDS.len() {
        n += FIELDS[i].1;
        i += 1;
    }
    n
};

/// Write `obs` over `out` (`out.len() == LEN`), in the order of [`FIELDS`].
pub fn write(obs: &Observation, out: &mut [f64]) {
    let p = &obs.params;
    let mut w = Writer { out, at: 0 };
    w.put(&[
        f64::from(obs.agent),
        f64::from(obs.game_over),
        f64::from(obs.variant),
        f64::from(obs.strategy),
        obs.tick as f64,
        obs.time,
    ]);
    w.put(&[
        p.radius,
        p.axle,
        p.max_speed,
        p.sensing_range,
        p.dt,
        p.capture_epsilon,
    ]);
    w.put(&[obs.pose.x, obs.pose.y, obs.pose.heading]);
    w.put(&obs.wheels);
    for r in &obs.robots {
        w.put(&[
            f64::from(r.present),
            f64::from(r.index),
            r.pose.x,
            r.pose.y,
            r.pose.heading,
        ]);
    }
    w.put(&obs.beams);
    w.put(&[f64::from(obs.gate_visible)]);
    w.put(obs.gate_seen.as_flattened());
    let g = &obs.gate;
    w.put(&[
        f64::from(g.known),
        g.o1[0],
        g.o1[1],
        g.o2[0],
        g.o2[1],
        g.theta1,
        g.theta2,
    ]);
    w.put(&[f64::from(obs.room.known), f64::from(obs.room.count)]);
    w.put(obs.room.vertices.as_flattened());
    debug_assert_eq!(w.at, LEN);
}

struct Writer<'a> {
    out: &'a mut [f64],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, values: &[f64]) {
        self.out[self.at..self.at + values.len()].copy_from_slice(values);
        self.at += values.len();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each field lands where the table says: a distinct value per field, read back by offset.
    #[test]
    fn every_field_is_written_where_the_table_puts_it() {
        let mut obs = Observation {
            agent: 2,
            tick: 77,
            time: 0.77,
            wheels: [0.1, -0.2],
            gate_visible: 1,
            ..Observation::default()
        };
        obs.beams[N_BEAMS - 1] = 3.5;
        obs.robots[2].index = 3;
        obs.room.vertices[MAX_ROOM_VERTICES - 1] = [6.5, 5.5];
        obs.gate.theta2 = 1.25;
        let mut out = vec![f64::NAN; LEN];
        write(&obs, &mut out);
        assert!(out.iter().all(|v| v.is_finite()), "every slot written");
        let at = |name: &str| {
            let mut offset = 0;
            for (n, len) in FIELDS {
                if n == name {
                    return &out[offset..offset + len];
                }
                offset += len;
            }
            panic!("no field {name}");
        };
        assert_eq!(at("agent"), [2.0]);
        assert_eq!(at("tick"), [77.0]);
        assert_eq!(at("time"), [0.77]);
        assert_eq!(at("wheels"), [0.1, -0.2]);
        assert_eq!(at("beams")[N_BEAMS - 1], 3.5);
        assert_eq!(at("robots")[2 * 5 + 1], 3.0);
        assert_eq!(at("gate_visible"), [1.0]);
        assert_eq!(at("gate")[6], 1.25);
        assert_eq!(&at("room")[2 + 2 * (MAX_ROOM_VERTICES - 1)..], [6.5, 5.5]);
    }
}
