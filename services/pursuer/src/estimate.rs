//! The team's estimate of the evader: the latest sighting (own this tick, or a teammate's of
//! the tick before), its velocity from the last two sightings (Eq. 4), extrapolated to now.

use pegsim_geometry::{unit, v2, Vec2};
use serde::{Deserialize, Serialize};

/// Most ticks between two sightings for their difference to give a velocity.
const MAX_VELOCITY_GAP: u64 = 20;

/// The evader as seen at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sighting {
    /// Position.
    pub position: [f64; 2],
    /// Heading.
    pub heading: f64,
    /// Tick of the observation.
    pub tick: u64,
}

/// What the pursuer keeps of the evader between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Track {
    /// Latest sighting.
    pub last: Option<Sighting>,
    /// The one before (an earlier tick).
    pub previous: Option<Sighting>,
}

/// The evader now, as far as the pursuer can tell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvaderEstimate {
    /// Position extrapolated to the current tick.
    pub position: Vec2,
    /// Heading at the last sighting.
    pub heading: f64,
    /// Velocity (m/s).
    pub velocity: Vec2,
    /// Ticks since the last sighting.
    pub age: u64,
}

impl Track {
    /// Fold in a sighting; older or same-tick sightings than the latest are ignored.
    pub fn add(&mut self, s: Sighting) {
        match self.last {
            Some(last) if s.tick <= last.tick => {}
            _ => {
                self.previous = self.last;
                self.last = Some(s);
            }
        }
    }

    /// The estimate at `tick`, with `speed` the evader's assumed speed when only one sighting
    /// is known (the evader always drives at full speed).
    pub fn estimate(&self, tick: u64, dt: f64, speed: f64) -> Option<EvaderEstimate> {
        let last = self.last?;
        let velocity = match self.previous {
            Some(prev) if last.tick - prev.tick <= MAX_VELOCITY_GAP => {
                (v2(last.position) - v2(prev.position)) / ((last.tick - prev.tick) as f64 * dt)
            }
            _ => unit(last.heading) * speed,
        };
        let age = tick.saturating_sub(last.tick);
        Some(EvaderEstimate {
            position: v2(last.position) + velocity * (age as f64 * dt),
            heading: last.heading,
            velocity,
            age,
        })
    }
}
