//! pegsim-coordinator: the pursuers' team channel, as a pure core.
//!
//! Each tick k the coordinator gathers every live pursuer's team message of tick k and relays
//! them all as the team state of tick k, which the pursuers read at tick k+1 (the one-tick
//! communication delay, the same in every mode). It keeps no state beyond which pursuers are
//! alive, so killing and restarting it loses nothing.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod ipc;
pub mod relay;
pub mod uds;
pub mod zenoh;

use pegsim_interfaces::{TeamMessage, TeamState, N_PURSUERS, PROTOCOL_VERSION};

/// What the coordinator prints on stdout (one JSON line) when it ends: the samples it ignored
/// because no pursuer of the run wrote them, by service (`team/up`), and its notifications
/// slower than the poll. The launcher adds them to the run's `foreign_samples` and
/// `latency.slow_notifies_by` (the coordinator's team state has no spare byte to carry the
/// count to the world each tick, as the agents' commands do).
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct CoordinatorReport {
    /// Samples ignored for their writer, by service.
    pub foreign_samples: std::collections::BTreeMap<String, u64>,
    /// Its `notify` calls that took longer than the poll ([`pegsim_transport::slow_wakes`]).
    #[serde(default)]
    pub slow_notifies: u64,
}

/// Why a message was not relayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Another protocol version.
    Version(u32),
    /// `from` is not the slot's pursuer.
    WrongSender {
        /// The slot (1..=3).
        slot: u8,
        /// What the message claimed.
        from: u8,
    },
    /// Written for another tick.
    WrongTick {
        /// Expected.
        expected: u64,
        /// Found.
        found: u64,
    },
}

/// The coordinator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Coordinator {
    alive: [bool; N_PURSUERS],
}

impl Default for Coordinator {
    fn default() -> Self {
        Coordinator::new()
    }
}

impl Coordinator {
    /// All three pursuers alive.
    pub fn new() -> Coordinator {
        Coordinator {
            alive: [true; N_PURSUERS],
        }
    }

    /// The pursuers in `alive` (by pursuer, 0-based) alive, the others lost: the team of one
    /// tick as the relay decides it (`pegsim_protocol::relay`).
    pub fn with_alive(alive: [bool; N_PURSUERS]) -> Coordinator {
        Coordinator { alive }
    }

    /// Mark pursuer `pursuer` (1..=3) alive or lost; out-of-range numbers are ignored.
    pub fn set_alive(&mut self, pursuer: u8, alive: bool) {
        if let Some(slot) = (pursuer as usize)
            .checked_sub(1)
            .and_then(|i| self.alive.get_mut(i))
        {
            *slot = alive;
        }
    }

    /// Which pursuers are alive.
    pub fn alive(&self) -> [bool; N_PURSUERS] {
        self.alive
    }

    /// Check a message for slot `slot` (1..=3) of tick `tick`.
    pub fn check(slot: u8, tick: u64, msg: &TeamMessage) -> Result<(), Refusal> {
        if msg.version != PROTOCOL_VERSION {
            return Err(Refusal::Version(msg.version));
        }
        if msg.from != slot {
            return Err(Refusal::WrongSender {
                slot,
                from: msg.from,
            });
        }
        if msg.tick != tick {
            return Err(Refusal::WrongTick {
                expected: tick,
                found: msg.tick,
            });
        }
        Ok(())
    }

    /// The team state of tick `tick` from the messages received (by slot); a missing, refused,
    /// or dead pursuer's slot is left empty.
    pub fn relay(&self, tick: u64, messages: &[Option<TeamMessage>; N_PURSUERS]) -> TeamState {
        let mut state = TeamState {
            version: PROTOCOL_VERSION,
            alive: self.alive.map(u8::from),
            valid: 1,
            tick,
            ..TeamState::default()
        };
        for (i, msg) in messages.iter().enumerate() {
            let slot = i as u8 + 1;
            let Some(msg) = msg else { continue };
            if !self.alive[i] {
                continue;
            }
            match Coordinator::check(slot, tick, msg) {
                Ok(()) => state.messages[i] = *msg,
                Err(why) => tracing::warn!(slot, tick, ?why, "team message refused"),
            }
        }
        state
    }
}

/// Fill in a team state's benchmark stamps right before it is sent: when the coordinator had
/// the tick's messages (`gathered_ns`), its CPU time, and now.
pub fn stamp_state(mut state: TeamState, gathered_ns: u64) -> TeamState {
    state.gathered_ns = gathered_ns;
    state.cpu_ns = pegsim_transport::clock::process_cpu_ns();
    state.sent_ns = pegsim_transport::clock::now_ns();
    state
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(from: u8, tick: u64) -> TeamMessage {
        TeamMessage {
            from,
            tick,
            ..TeamMessage::default()
        }
    }

    #[test]
    fn relays_every_live_pursuers_message() {
        let c = Coordinator::new();
        let state = c.relay(7, &[Some(msg(1, 7)), None, Some(msg(3, 7))]);
        assert_eq!(state.tick, 7);
        assert_eq!(state.valid, 1);
        assert_eq!(state.messages[0].from, 1);
        assert_eq!(state.messages[1].from, 0);
        assert_eq!(state.messages[2].from, 3);
    }

    #[test]
    fn refuses_wrong_sender_tick_and_dead_pursuers() {
        let mut c = Coordinator::new();
        c.set_alive(2, false);
        let state = c.relay(5, &[Some(msg(2, 5)), Some(msg(2, 5)), Some(msg(3, 4))]);
        assert!(state.messages.iter().all(|m| m.from == 0));
        assert_eq!(state.alive, [1, 0, 1]);
        c.set_alive(9, false); // ignored, no panic
    }
}
