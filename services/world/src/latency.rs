//! Per-hop latency of the lockstep tick (the game benchmark, `pegsim bench game`).
//!
//! Every message of a tick carries `CLOCK_MONOTONIC` stamps (one clock for all processes of a
//! machine): the world stamps each observation as it sends it; the agent stamps when it took
//! the observation in, when it had read its sensor frame, and when it sent its command; a
//! pursuer stamps its team message; the coordinator stamps when it had the tick's messages and
//! when it sent the team state. The world, which receives all of it, turns the stamps into
//! HDR histograms (ns, 3 significant digits), one per hop:
//!
//! | hop | from → to |
//! |---|---|
//! | `publish` | the world starts tick k → its last observation (and sensor frame) is sent |
//! | `observation` | the world sends observation k → the agent has it (per agent) |
//! | `sensor_read` | the agent has observation k → it has read its sensor frame whole |
//! | `compute` | the agent is ready (observation, frame, team state) → it sends its command |
//! | `command` | the agent sends command k → the world has it (per agent) |
//! | `team_up` | the last pursuer sends its team message k → the coordinator has them all |
//! | `relay` | the coordinator has them all → it sends team state k |
//! | `team_down` | the coordinator sends team state k → the world has it |
//! | `coordinator` | the last pursuer sends its team message k → the world has team state k |
//! | `lockstep` | the world starts tick k → it has every command and the team state of k |
//! | `tick` | the world starts tick k → it starts tick k+1 (the whole loop, physics included) |
//!
//! Each process also puts its CPU time (`CLOCK_PROCESS_CPUTIME_ID`) in its messages, so the
//! report has the CPU time per tick of every process of the run. The recorder only reads the
//! stamps: the game never sees them, and the trajectory is the same with or without it.

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use pegsim_interfaces::{TeamState, WheelCommand, N_ROBOTS};
use pegsim_transport::clock::{now_ns, process_cpu_ns};
use pegsim_transport::sensor;
use serde::{Deserialize, Serialize};

/// The hops, in the order of a tick.
pub const HOPS: [&str; 11] = [
    "publish",
    "observation",
    "sensor_read",
    "compute",
    "command",
    "team_up",
    "relay",
    "team_down",
    "coordinator",
    "lockstep",
    "tick",
];

/// The control step at which the real-time factor is quoted (issue 6: 10 ms).
pub const CONTROL_STEP_S: f64 = 0.01;

/// Summary of one hop's histogram, with the histogram itself (`recorded`: value and count of
/// every non-empty bucket), so that reports can merge games exactly.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct HopStats {
    /// Samples.
    pub count: u64,
    /// Smallest, ns.
    pub min_ns: u64,
    /// Median, ns.
    pub p50_ns: u64,
    /// 90th percentile, ns.
    pub p90_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// 99.9th percentile, ns.
    pub p999_ns: u64,
    /// Largest, ns.
    pub max_ns: u64,
    /// Mean, ns.
    pub mean_ns: f64,
    /// (value ns, count) of every non-empty bucket.
    pub recorded: Vec<(u64, u64)>,
}

impl HopStats {
    /// The summary of `h`.
    pub fn of(h: &Histogram<u64>) -> HopStats {
        if h.is_empty() {
            return HopStats::default();
        }
        HopStats {
            count: h.len(),
            min_ns: h.min(),
            p50_ns: h.value_at_quantile(0.5),
            p90_ns: h.value_at_quantile(0.9),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            max_ns: h.max(),
            mean_ns: h.mean(),
            recorded: h
                .iter_recorded()
                .map(|v| (v.value_iterated_to(), v.count_at_value()))
                .collect(),
        }
    }
}

/// A histogram for latencies from 1 ns to an hour, 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    // 1 ns .. 3600 s with 3 digits is within hdrhistogram's limits; this cannot fail.
    Histogram::new_with_bounds(1, 3_600_000_000_000, 3).unwrap_or_else(|_| {
        Histogram::new(3).unwrap_or_else(|_| unreachable!("3 significant digits are valid"))
    })
}

/// What the world reports of the latencies of a game.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    /// One entry per hop of [`HOPS`] that has samples.
    pub hops: BTreeMap<String, HopStats>,
    /// Ticks measured.
    pub ticks: u64,
    /// Wall time from the start of the first measured tick to the end of the last, s.
    pub wall_s: f64,
    /// Real-time factor at a 10 ms control step: ticks × 10 ms / wall time.
    pub rtf_10ms: f64,
    /// CPU time per tick of each process that reported it (`world`, `evader`, `p1`..,
    /// `coordinator`), ns.
    pub cpu_ns_per_tick: BTreeMap<String, f64>,
    /// The sum of `cpu_ns_per_tick`.
    pub cpu_ns_per_tick_total: f64,
    /// Sensor frame size, bytes.
    pub sensor_bytes: u64,
    /// Sensor frames whose checksum came back wrong (0: every frame was read whole).
    pub sensor_mismatches: u64,
    #[serde(default)]
    /// Ticks on which some process (the world, or an agent as its command says) moved on
    /// because its wait polled, not because it was woken: lost wake-ups, unless a process
    /// really was missing (a restart, a missed deadline).
    pub advanced_by_poll: u64,
    #[serde(default)]
    /// The same, by process (`world`, `evader`, `p1`..): waits that advanced on the poll.
    pub advanced_by_poll_by: BTreeMap<String, u64>,
    #[serde(default)]
    /// Of `advanced_by_poll_by`, the waits whose poll found a notification waiting in the
    /// listener that had not woken it: lost wake-ups proper. The rest were late (the sample
    /// came before its notification: a sender preempted between the two for longer than the
    /// poll), or ended by a look after 100 ms without any notification
    /// (`pegsim_transport::RESCUE`).
    pub lost_wakeups_by: BTreeMap<String, u64>,
    /// What the world's waits did (iceoryx2 only): blocks, wake-ups, polls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_waits: Option<pegsim_transport::WaitStats>,
    /// By sender (`world`, `evader`, `p1`..; iceoryx2): notifications that took longer than
    /// the 2 ms poll inside `notify` (an agent's: ticks whose command said so; the
    /// coordinator's, `coordinator`, added by the launcher from the coordinator's own count at
    /// its end, so only in a `pegsim run`'s report). The sender was
    /// preempted between its receiver's event bit and the socket write that wakes it; a
    /// receiver whose poll ran out in between finds the bit without a wake-up, which its wait
    /// counts as lost (`lost_wakeups_by`): a late sender, not a lost notification.
    #[serde(default)]
    pub slow_notifies_by: BTreeMap<String, u64>,
    /// By agent (`evader`, `p1`..): wake-ups in its waits for a tick after which it still had
    /// to wait (e.g. a pursuer woken by its observation before the team state), as its
    /// commands report them (`pegsim_transport::agent::woken_in_vain`; 0 from an agent that
    /// keeps no account).
    #[serde(default)]
    pub woken_in_vain_by: BTreeMap<String, u64>,
    /// The `compute` hop of each agent alone (`evader`, `p1`..): what one robot's program
    /// costs per tick, e.g. a user's Python evader beside pegsim's pursuers.
    #[serde(default)]
    pub compute_by_agent: BTreeMap<String, HopStats>,
}

/// CPU samples of one process: (cpu ns, tick) first and last.
#[derive(Debug, Clone, Copy, Default)]
struct CpuTrack {
    first: Option<(u64, u64)>,
    last: Option<(u64, u64)>,
}

impl CpuTrack {
    fn sample(&mut self, cpu_ns: u64, tick: u64) {
        if cpu_ns == 0 {
            return;
        }
        if self.first.is_none() {
            self.first = Some((cpu_ns, tick));
        }
        self.last = Some((cpu_ns, tick));
    }

    fn per_tick(&self) -> Option<f64> {
        let ((c0, t0), (c1, t1)) = (self.first?, self.last?);
        (t1 > t0).then(|| c1.saturating_sub(c0) as f64 / (t1 - t0) as f64)
    }
}

/// Records the hops of every tick of a game.
pub struct HopRecorder {
    hists: Vec<Histogram<u64>>,
    sensor_bytes: u64,
    sensor_mismatches: u64,
    tick: u64,
    started_ns: Option<u64>,
    first_start_ns: Option<u64>,
    last_end_ns: u64,
    ticks: u64,
    obs_sent_ns: [u64; N_ROBOTS],
    /// The `compute` hop per robot index.
    compute_by_agent: Vec<Histogram<u64>>,
    cpu: BTreeMap<String, CpuTrack>,
    polled_this_tick: bool,
    advanced_by_poll: u64,
    advanced_by_poll_by: BTreeMap<String, u64>,
    lost_wakeups_by: BTreeMap<String, u64>,
    slow_notifies_by: BTreeMap<String, u64>,
    woken_in_vain_by: BTreeMap<String, u64>,
    world_waits: Option<pegsim_transport::WaitStats>,
}

/// Record `to_ns − from_ns` in `h`, unless a stamp is missing (0: not measured).
fn record_span(h: &mut Histogram<u64>, from_ns: u64, to_ns: u64) {
    if from_ns == 0 || to_ns == 0 {
        return;
    }
    let _ = h.record(to_ns.saturating_sub(from_ns).max(1));
}

fn hop(name: &str) -> usize {
    HOPS.iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| unreachable!("{name} is a hop"))
}

/// Every process that reports polls, at 0 until it polls, so that the report has the same
/// shape in every run (docs/examples/run-report.json).
fn polling_processes() -> BTreeMap<String, u64> {
    std::iter::once("world".to_string())
        .chain(pegsim_interfaces::AgentId::ALL.iter().map(|a| a.name()))
        .map(|who| (who, 0))
        .collect()
}

impl HopRecorder {
    /// A recorder for a game whose agents get `sensor_bytes`-byte frames.
    pub fn new(sensor_bytes: u64) -> HopRecorder {
        HopRecorder {
            hists: HOPS.iter().map(|_| histogram()).collect(),
            sensor_bytes,
            sensor_mismatches: 0,
            tick: 0,
            started_ns: None,
            first_start_ns: None,
            last_end_ns: 0,
            ticks: 0,
            obs_sent_ns: [0; N_ROBOTS],
            compute_by_agent: (0..N_ROBOTS).map(|_| histogram()).collect(),
            cpu: BTreeMap::new(),
            polled_this_tick: false,
            advanced_by_poll: 0,
            // Every process that reports polls is listed, at 0 until it polls, so the report
            // has the same shape in every run (docs/examples/run-report.json).
            advanced_by_poll_by: polling_processes(),
            lost_wakeups_by: polling_processes(),
            slow_notifies_by: polling_processes(),
            woken_in_vain_by: pegsim_interfaces::AgentId::ALL
                .iter()
                .map(|a| (a.name(), 0))
                .collect(),
            world_waits: None,
        }
    }

    /// `who`'s wait of this tick moved on because it polled, not because it was woken;
    /// `lost`: its poll found a notification that had not woken it.
    pub fn advanced_by_poll(&mut self, who: &str, lost: bool) {
        self.polled_this_tick = true;
        *self.advanced_by_poll_by.entry(who.to_string()).or_default() += 1;
        if lost {
            *self.lost_wakeups_by.entry(who.to_string()).or_default() += 1;
        }
    }

    /// The world's wait counters, for the report.
    pub fn world_waits(&mut self, stats: pegsim_transport::WaitStats) {
        self.world_waits = Some(stats);
    }

    fn record(&mut self, name: &str, from_ns: u64, to_ns: u64) {
        record_span(&mut self.hists[hop(name)], from_ns, to_ns);
    }

    /// The world starts tick `tick` (now).
    pub fn tick_started(&mut self, tick: u64) {
        let now = now_ns();
        if let Some(prev) = self.started_ns {
            self.record("tick", prev, now);
        }
        self.first_start_ns.get_or_insert(now);
        self.started_ns = Some(now);
        self.tick = tick;
        self.obs_sent_ns = [0; N_ROBOTS];
    }

    /// The world sent robot `index`'s observation at `sent_ns`.
    pub fn observation_sent(&mut self, index: usize, sent_ns: u64) {
        if let Some(slot) = self.obs_sent_ns.get_mut(index) {
            *slot = sent_ns;
        }
    }

    /// Every observation of the tick is out (now).
    pub fn published(&mut self) {
        if let Some(start) = self.started_ns {
            self.record("publish", start, now_ns());
        }
    }

    /// Robot `index`'s command of the tick arrived at `received_ns`.
    pub fn command(&mut self, index: usize, cmd: &WheelCommand, received_ns: u64) {
        let sent = self.obs_sent_ns.get(index).copied().unwrap_or(0);
        self.record("observation", sent, cmd.obs_received_ns);
        if self.sensor_bytes > 0 {
            self.record("sensor_read", cmd.obs_received_ns, cmd.sensor_done_ns);
            let want = sensor::expected_sum(self.sensor_bytes, sensor::base(cmd.tick, index as u8));
            if cmd.sensor_sum != want {
                self.sensor_mismatches += 1;
            }
        }
        self.record("compute", cmd.sensor_done_ns, cmd.sent_ns);
        if let Some(h) = self.compute_by_agent.get_mut(index) {
            record_span(h, cmd.sensor_done_ns, cmd.sent_ns);
        }
        self.record("command", cmd.sent_ns, received_ns);
        let name = pegsim_interfaces::AgentId::from_index(index).map_or("?".into(), |a| a.name());
        if cmd.reserved & pegsim_transport::agent::POLLED != 0 {
            let lost = cmd.reserved & pegsim_transport::agent::FOUND_PENDING != 0;
            self.advanced_by_poll(&name, lost);
        }
        if cmd.reserved & pegsim_transport::agent::SLOW_NOTIFY != 0 {
            *self.slow_notifies_by.entry(name.clone()).or_default() += 1;
        }
        *self.woken_in_vain_by.entry(name.clone()).or_default() +=
            u64::from(pegsim_transport::agent::woken_in_vain(cmd));
        self.cpu
            .entry(name)
            .or_default()
            .sample(cmd.cpu_ns, self.tick);
    }

    /// The coordinator's team state of the tick arrived at `received_ns`.
    pub fn team(&mut self, state: &TeamState, received_ns: u64) {
        let last_up = state
            .messages
            .iter()
            .filter(|m| m.from != 0)
            .map(|m| m.sent_ns)
            .max()
            .unwrap_or(0);
        self.record("team_up", last_up, state.gathered_ns);
        self.record("relay", state.gathered_ns, state.sent_ns);
        self.record("team_down", state.sent_ns, received_ns);
        self.record("coordinator", last_up, received_ns);
        self.cpu
            .entry("coordinator".into())
            .or_default()
            .sample(state.cpu_ns, self.tick);
    }

    /// Every command and the team state of the tick are in (now).
    pub fn collected(&mut self) {
        let now = now_ns();
        if let Some(start) = self.started_ns {
            self.record("lockstep", start, now);
            self.ticks += 1;
            self.last_end_ns = now;
        }
        self.advanced_by_poll += u64::from(std::mem::take(&mut self.polled_this_tick));
        let tick = self.tick;
        self.cpu
            .entry("world".into())
            .or_default()
            .sample(process_cpu_ns(), tick);
    }

    /// The report of the game so far.
    pub fn report(&self) -> LatencyReport {
        let hops = HOPS
            .iter()
            .zip(&self.hists)
            .filter(|(_, h)| !h.is_empty())
            .map(|(name, h)| (name.to_string(), HopStats::of(h)))
            .collect();
        let wall_s = self
            .first_start_ns
            .map_or(0.0, |s| self.last_end_ns.saturating_sub(s) as f64 / 1e9);
        let cpu_ns_per_tick: BTreeMap<String, f64> = self
            .cpu
            .iter()
            .filter_map(|(k, c)| c.per_tick().map(|v| (k.clone(), v)))
            .collect();
        LatencyReport {
            hops,
            ticks: self.ticks,
            wall_s,
            rtf_10ms: if wall_s > 0.0 {
                self.ticks as f64 * CONTROL_STEP_S / wall_s
            } else {
                0.0
            },
            cpu_ns_per_tick_total: cpu_ns_per_tick.values().sum(),
            cpu_ns_per_tick,
            sensor_bytes: self.sensor_bytes,
            sensor_mismatches: self.sensor_mismatches,
            advanced_by_poll: self.advanced_by_poll,
            advanced_by_poll_by: self.advanced_by_poll_by.clone(),
            lost_wakeups_by: self.lost_wakeups_by.clone(),
            woken_in_vain_by: self.woken_in_vain_by.clone(),
            world_waits: self.world_waits,
            slow_notifies_by: {
                let mut by = self.slow_notifies_by.clone();
                by.insert("world".into(), pegsim_transport::slow_wakes());
                by
            },
            compute_by_agent: self
                .compute_by_agent
                .iter()
                .enumerate()
                .filter(|(_, h)| !h.is_empty())
                .filter_map(|(i, h)| {
                    let agent = pegsim_interfaces::AgentId::from_index(i)?;
                    Some((agent.name(), HopStats::of(h)))
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_interfaces::TeamMessage;

    #[test]
    fn hops_come_from_the_stamps() {
        let mut r = HopRecorder::new(64);
        r.tick_started(5);
        r.observation_sent(1, 1_000);
        r.published();
        let tick = 5;
        let cmd = WheelCommand {
            tick,
            obs_received_ns: 1_500,
            sensor_done_ns: 1_700,
            sent_ns: 2_700,
            sensor_sum: sensor::expected_sum(64, sensor::base(tick, 1)),
            ..WheelCommand::default()
        };
        r.command(1, &cmd, 3_000);
        let mut state = TeamState::default();
        state.messages[0] = TeamMessage {
            from: 1,
            sent_ns: 2_800,
            ..TeamMessage::default()
        };
        state.gathered_ns = 2_900;
        state.sent_ns = 2_950;
        r.team(&state, 3_100);
        r.collected();
        let rep = r.report();
        let p50 = |h: &str| rep.hops[h].p50_ns;
        assert_eq!(p50("observation"), 500);
        assert_eq!(p50("sensor_read"), 200);
        assert_eq!(p50("compute"), 1_000);
        assert_eq!(p50("command"), 300);
        assert_eq!(p50("team_up"), 100);
        assert_eq!(p50("relay"), 50);
        assert_eq!(p50("team_down"), 150);
        assert_eq!(p50("coordinator"), 300);
        assert_eq!(rep.ticks, 1);
        assert_eq!(rep.sensor_mismatches, 0);
        assert!(rep.hops.contains_key("lockstep") && !rep.hops.contains_key("tick"));
        let recorded: u64 = rep.hops["compute"].recorded.iter().map(|(_, c)| c).sum();
        assert_eq!(recorded, 1);
        // Robot 1 is pursuer 1: its compute alone, and no entry for the agents that sent none.
        assert_eq!(
            rep.compute_by_agent.keys().collect::<Vec<_>>(),
            ["p1"],
            "{:?}",
            rep.compute_by_agent
        );
        assert_eq!(rep.compute_by_agent["p1"].p50_ns, 1_000);
    }

    #[test]
    fn a_wrong_sensor_checksum_is_counted() {
        let mut r = HopRecorder::new(64);
        r.tick_started(0);
        let cmd = WheelCommand {
            sensor_sum: 1,
            ..WheelCommand::default()
        };
        r.command(0, &cmd, 10);
        assert_eq!(r.report().sensor_mismatches, 1);
    }

    #[test]
    fn ticks_advanced_by_a_poll_are_counted_once_each() {
        let mut r = HopRecorder::new(0);
        r.tick_started(0);
        r.command(0, &WheelCommand::default(), 10);
        r.collected();
        assert_eq!(r.report().advanced_by_poll, 0);
        r.tick_started(1);
        let polled = WheelCommand {
            reserved: pegsim_transport::agent::POLLED,
            ..WheelCommand::default()
        };
        r.command(2, &polled, 10);
        r.advanced_by_poll("world", false);
        r.collected();
        r.tick_started(2);
        r.collected();
        let rep = r.report();
        assert_eq!(rep.advanced_by_poll, 1);
        assert_eq!(rep.advanced_by_poll_by["p2"], 1);
        assert_eq!(rep.advanced_by_poll_by["world"], 1);
    }

    #[test]
    fn slow_notifications_are_counted_by_sender() {
        let mut r = HopRecorder::new(0);
        r.tick_started(0);
        let slow = WheelCommand {
            reserved: pegsim_transport::agent::SLOW_NOTIFY,
            ..WheelCommand::default()
        };
        r.command(0, &slow, 10);
        r.command(1, &WheelCommand::default(), 10);
        r.collected();
        let rep = r.report();
        assert_eq!(rep.slow_notifies_by["evader"], 1);
        assert_eq!(rep.slow_notifies_by["p1"], 0);
        // The world's own count comes from its notifier, in every report.
        assert!(rep.slow_notifies_by.contains_key("world"));
        // A slow notification is not a poll.
        assert_eq!(rep.advanced_by_poll, 0);
    }

    #[test]
    fn agents_wake_ups_in_vain_are_totalled_by_agent() {
        use pegsim_transport::agent::{IN_VAIN_SHIFT, POLLED};
        let mut r = HopRecorder::new(0);
        for (tick, in_vain) in [(0u64, 1u8), (1, 7)] {
            r.tick_started(tick);
            let cmd = WheelCommand {
                tick,
                // Beside the poll bit, which it must not be read from.
                reserved: (in_vain << IN_VAIN_SHIFT) | POLLED,
                ..WheelCommand::default()
            };
            r.command(1, &cmd, 10);
            r.command(0, &WheelCommand::default(), 10);
            r.collected();
        }
        let rep = r.report();
        assert_eq!(rep.woken_in_vain_by["p1"], 8);
        assert_eq!(rep.woken_in_vain_by["evader"], 0);
        assert_eq!(rep.woken_in_vain_by["p3"], 0, "every agent listed");
    }
}
