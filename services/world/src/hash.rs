//! The trajectory hash: FNV-1a (64 bit) over the bit patterns of every tick's poses and applied
//! wheel speeds, then the end tick and outcome. Portable and order-exact: any difference in any
//! tick changes it.

use pegsim_interfaces::{Pose, N_ROBOTS};

const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;

/// Running FNV-1a hash of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrajectoryHash(u64);

impl Default for TrajectoryHash {
    fn default() -> Self {
        TrajectoryHash::new()
    }
}

impl TrajectoryHash {
    /// The empty hash.
    pub fn new() -> TrajectoryHash {
        TrajectoryHash(OFFSET)
    }

    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(PRIME);
        }
    }

    fn f64(&mut self, v: f64) {
        self.bytes(&v.to_bits().to_le_bytes());
    }

    /// Fold in tick `tick`: its poses (x, y, heading by robot) and the wheel speeds applied
    /// from it — what its recorded frame holds, taken straight from the world so that a tick
    /// nobody records needs no frame.
    pub fn add_tick(&mut self, tick: u64, poses: &[Pose; N_ROBOTS], wheels: &[[f64; 2]; N_ROBOTS]) {
        self.bytes(&tick.to_le_bytes());
        for p in poses {
            [p.x, p.y, p.heading].iter().for_each(|&v| self.f64(v));
        }
        for w in wheels {
            w.iter().for_each(|&v| self.f64(v));
        }
    }

    /// Fold in the end of the game.
    pub fn add_end(&mut self, tick: u64, outcome: u8, poses: &[Pose; N_ROBOTS]) {
        self.bytes(&tick.to_le_bytes());
        self.bytes(&[outcome]);
        for p in poses {
            self.f64(p.x);
            self.f64(p.y);
            self.f64(p.heading);
        }
    }

    /// Hex digest.
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}
