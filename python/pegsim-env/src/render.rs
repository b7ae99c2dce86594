//! `render()`'s picture: the room, its gate, every robot and its sensing circle, drawn from
//! ground truth into an RGB image (row-major, 3 bytes a pixel), north up.
//!
//! Drawn in Rust and per pixel (a few hundred thousand point tests), because a learner that
//! renders every step would otherwise spend its time in Python drawing circles.

use pegsim_world::World;

/// Background, outside the room.
const OUTSIDE: [u8; 3] = [255, 255, 255];
/// The room's floor.
const FLOOR: [u8; 3] = [236, 236, 236];
/// Walls.
const WALL: [u8; 3] = [40, 40, 40];
/// The exit gate.
const GATE: [u8; 3] = [30, 170, 60];
/// The evader, then the pursuers P1..P3.
const ROBOT: [[u8; 3]; 4] = [[215, 40, 40], [30, 90, 200], [20, 150, 200], [110, 60, 190]];
/// Margin around the room, in metres.
const MARGIN: f64 = 0.3;

/// Draw `world` into `out` (`width * height * 3` bytes).
pub fn draw(world: &World, width: usize, height: usize, out: &mut [u8]) {
    assert_eq!(
        out.len(),
        width * height * 3,
        "an RGB image of width × height"
    );
    let scenario = world.scenario();
    let room = &scenario.vertices;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for v in room {
        for a in 0..2 {
            lo[a] = lo[a].min(v[a] - MARGIN);
            hi[a] = hi[a].max(v[a] + MARGIN);
        }
    }
    // One scale for both axes (no stretching), the room centred.
    let scale = (width as f64 / (hi[0] - lo[0])).min(height as f64 / (hi[1] - lo[1]));
    let px = 1.0 / scale;
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let params = scenario.params;
    let poses = world.poses();
    let wall = 1.5 * px;
    // Squared distances in the pixel loop (no square roots): the sensing circle's ring, 1.2
    // pixels wide, and a body at least 2 pixels across.
    let ring = (
        sq((params.sensing_range - 0.6 * px).max(0.0)),
        sq(params.sensing_range + 0.6 * px),
    );
    let body2 = sq(params.radius.max(2.0 * px));
    // Each robot's heading, for its spoke.
    let headings = poses.map(|p| pegsim_math::sin_cos(p.heading));
    for row in 0..height {
        for col in 0..width {
            let x = centre[0] + (col as f64 + 0.5 - width as f64 / 2.0) * px;
            let y = centre[1] - (row as f64 + 0.5 - height as f64 / 2.0) * px;
            let mut colour = if inside(room, x, y) { FLOOR } else { OUTSIDE };
            if room
                .iter()
                .zip(room.iter().cycle().skip(1))
                .any(|(a, b)| segment_distance2(*a, *b, x, y) <= wall * wall)
            {
                colour = WALL;
            }
            if segment_distance2(scenario.gate[0], scenario.gate[1], x, y) <= 4.0 * wall * wall {
                colour = GATE;
            }
            for (i, pose) in poses.iter().enumerate() {
                let d2 = sq(x - pose.x) + sq(y - pose.y);
                if ring.0 <= d2 && d2 <= ring.1 {
                    colour = blend(colour, ROBOT[i]);
                }
            }
            for (i, pose) in poses.iter().enumerate() {
                let d2 = sq(x - pose.x) + sq(y - pose.y);
                if d2 <= body2 {
                    colour = ROBOT[i];
                    // The heading: a dark spoke from the centre to the rim.
                    let (s, c) = headings[i];
                    let along = (x - pose.x) * c + (y - pose.y) * s;
                    let across = (-(x - pose.x) * s + (y - pose.y) * c).abs();
                    if along > 0.0 && across <= 0.8 * px {
                        colour = WALL;
                    }
                }
            }
            out[(row * width + col) * 3..][..3].copy_from_slice(&colour);
        }
    }
}

/// Whether (x, y) is inside the convex, counter-clockwise `room`.
fn inside(room: &[[f64; 2]], x: f64, y: f64) -> bool {
    room.iter()
        .zip(room.iter().cycle().skip(1))
        .all(|(a, b)| (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) >= 0.0)
}

/// Squared distance from (x, y) to the segment a–b.
fn segment_distance2(a: [f64; 2], b: [f64; 2], x: f64, y: f64) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((x - a[0]) * dx + (y - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    sq(x - a[0] - t * dx) + sq(y - a[1] - t * dy)
}

fn sq(v: f64) -> f64 {
    v * v
}

/// Half of `over` on `under`.
fn blend(under: [u8; 3], over: [u8; 3]) -> [u8; 3] {
    [0, 1, 2].map(|i| ((u16::from(under[i]) + u16::from(over[i])) / 2) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::{load_scenario, Game};

    /// The picture holds each robot's colour where the robot is, the gate's, and the floor.
    #[test]
    fn the_picture_shows_the_room_the_gate_and_every_robot() {
        let game =
            Game::new(load_scenario("paper").expect("paper"), 1, [false; 4], false).expect("game");
        let (w, h) = (320, 240);
        let mut image = vec![0u8; w * h * 3];
        draw(game.world(), w, h, &mut image);
        let pixels: Vec<[u8; 3]> = image.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        for colour in [FLOOR, WALL, GATE, OUTSIDE, ROBOT[0]] {
            assert!(pixels.contains(&colour), "{colour:?} drawn");
        }
        // The pursuers start on the gate side, overlapping: at least one pursuer colour shows.
        assert!(ROBOT[1..].iter().any(|c| pixels.contains(c)));
    }
}
