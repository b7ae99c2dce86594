//! One game across three "hosts": three Linux network namespaces made by the test, one
//! `pegsim host` in each, talking Zenoh over veth pairs.
//!
//! Layout (private addresses, only inside the namespaces the test made, names unique per test):
//!
//! ```text
//!   [a] world, coordinator ── 10.77.1.1/24 ═veth═ 10.77.1.2/24 ── [b] pursuer1..3
//!     listens tcp/0.0.0.0:7447 ─ 10.77.2.1/24 ═veth═ 10.77.2.2/24 ── [c] evader
//! ```
//!
//! b and c have no route to each other: everything an agent host receives comes over its one
//! veth from a, and the byte counters of that veth say what was routed to it (key scoping).
//!
//! Each host has its own iceoryx2 domain (`PEGSIM_IOX2_DOMAIN`): a is the test's own domain (so
//! the harness's listings and truth monitor look at the world's host), b and c each a scratch
//! domain. Network namespaces do not separate `/dev/shm`: in one shared domain the agent hosts'
//! supervisors would see the world's nodes and could read ground truth through shared memory,
//! which real hosts never can; the test shows the domains apart (one host's listing does not
//! see another's nodes).
//!
//! The guard ([`Hosts`]) kills every process it started (each `pegsim host` with its process
//! group) and deletes the namespaces (with them the veth pairs) when dropped, also on panic.
//! Without root or `ip netns` the tests fail saying so; they never pass silently.

use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

use pegsim_e2e::{
    assert_same_game, bin, children_of, domain, parse_one_json, poll_until, proc_cmdline,
    send_signal, sim_json, unique_run_id, ChildGuard, Signal, TruthMonitor, Value, GAME,
};
use pegsim_transport::{Domain, ScratchDomain};

/// Where the world's host listens (every address of namespace a).
const LISTEN: &str = "tcp/0.0.0.0:7447";

/// How each host reaches the world's host.
const ENDPOINTS: [&str; 3] = [LISTEN, "tcp/10.77.1.1:7447", "tcp/10.77.2.1:7447"];

/// The roles of hosts a, b and c: world and coordinator, the pursuers, the evader.
const ROLES: [&str; 3] = ["world,coordinator", "pursuer1,pursuer2,pursuer3", "evader"];

fn ip(args: &[&str]) -> Result<String, String> {
    static TOOLS: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    TOOLS.get_or_init(pegsim_e2e::ensure_system_tools).clone()?;
    let out = Command::new("ip").args(args).output().map_err(|e| {
        format!("cannot run `ip`: {e} (these tests need iproute2, root and network namespaces)")
    })?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "`ip {}` failed: {} (these tests need root and network namespaces)",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Three namespaces, two veth pairs, the hosts' processes; all removed on drop.
struct Hosts {
    names: [String; 3],
    /// The agent hosts' veth ends: b's, c's.
    agent_links: [String; 2],
    /// a's veth ends, towards b and towards c.
    world_links: [String; 2],
    procs: Vec<ChildGuard>,
    log_dir: std::path::PathBuf,
    /// b's and c's iceoryx2 domains (a's is the test's own).
    domains: [ScratchDomain; 2],
    made: Vec<String>,
}

impl Hosts {
    fn new(test: &str) -> Hosts {
        static N: AtomicU32 = AtomicU32::new(0);
        let tag = format!(
            "{}{}",
            std::process::id() % 100_000,
            N.fetch_add(1, Ordering::Relaxed)
        );
        let log_dir = std::env::temp_dir()
            .join("pegsim-e2e")
            .join(unique_run_id(test));
        std::fs::create_dir_all(&log_dir)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", log_dir.display()));
        let mut hosts = Hosts {
            names: ["a", "b", "c"].map(|s| format!("ph{tag}{s}")),
            agent_links: [format!("vh{tag}ba"), format!("vh{tag}ca")],
            world_links: [format!("vh{tag}ab"), format!("vh{tag}ac")],
            procs: Vec::new(),
            log_dir,
            domains: [
                Domain::scratch(&format!("hosts-{test}-b")),
                Domain::scratch(&format!("hosts-{test}-c")),
            ],
            made: Vec::new(),
        };
        if let Err(e) = hosts.build() {
            panic!("cannot make the test's network namespaces: {e}");
        }
        hosts
    }

    fn build(&mut self) -> Result<(), String> {
        for name in &self.names {
            ip(&["netns", "add", name])?;
            self.made.push(name.clone());
            ip(&["-n", name, "link", "set", "lo", "up"])?;
        }
        let a = self.names[0].clone();
        for i in [1, 2] {
            let (near, far) = (
                self.world_links[i - 1].clone(),
                self.agent_links[i - 1].clone(),
            );
            let other = &self.names[i];
            ip(&[
                "link", "add", &near, "netns", &a, "type", "veth", "peer", "name", &far, "netns",
                other,
            ])?;
            for (ns, link, addr) in [(&a, &near, 1), (other, &far, 2)] {
                ip(&[
                    "-n",
                    ns,
                    "addr",
                    "add",
                    &format!("10.77.{i}.{addr}/24"),
                    "dev",
                    link,
                ])?;
                ip(&["-n", ns, "link", "set", link, "up"])?;
            }
        }
        Ok(())
    }

    /// Start `pegsim host` in every namespace for run `run_id` with the game flags `game`.
    fn start(&mut self, run_id: &str, game: &[&str]) {
        self.start_with(run_id, ROLES, game);
    }

    /// [`Hosts::start`] with these roles on hosts a, b, c.
    fn start_with(&mut self, run_id: &str, roles: [&str; 3], game: &[&str]) {
        self.start_each(run_id, roles, [&[], &[], &[]], game);
    }

    /// [`Hosts::start_with`], host i also given the flags `own[i]`.
    fn start_each(&mut self, run_id: &str, roles: [&str; 3], own: [&[&str]; 3], game: &[&str]) {
        for i in 0..3 {
            self.start_host(i, run_id, roles[i], own[i], game);
        }
    }

    /// Start host `i` (0: a, 1: b, 2: c; in this order, for [`Hosts::finish`]) with `roles`
    /// and the flags `own`.
    fn start_host(&mut self, i: usize, run_id: &str, roles: &str, own: &[&str], game: &[&str]) {
        let side = ["a", "b", "c"][i];
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &self.names[i]])
            .arg(bin("pegsim"))
            .args(["host", "--json", "--run-id", run_id, "--roles", roles]);
        let flag = if i == 0 {
            "--zenoh-listen"
        } else {
            "--zenoh-connect"
        };
        cmd.args([flag, ENDPOINTS[i]]).args(own).args(game);
        if i > 0 {
            let (key, value) = self.domains[i - 1].env();
            cmd.env(key, value);
        }
        let label = format!("{run_id}-{side}");
        self.procs
            .push(ChildGuard::spawn(&label, cmd, &self.log_dir));
    }

    /// Wait for the three hosts of the last `start` to end well; their reports (a, b, c).
    fn finish(&mut self) -> [Value; 3] {
        let out = self.finish_hosts(&[0, 1, 2]);
        [out[0].clone(), out[1].clone(), out[2].clone()]
    }

    /// Wait for hosts `which` (0: a, 1: b, 2: c) of the last `start` to end well; their
    /// reports.
    fn finish_hosts(&mut self, which: &[usize]) -> Vec<Value> {
        let at = self.procs.len() - 3;
        let mut out = Vec::new();
        for &i in which {
            let p = &mut self.procs[at + i];
            let label = p.label().to_string();
            p.expect_success(GAME, &format!("pegsim host ({label})"));
            out.push(parse_one_json(&p.stdout(), &label));
        }
        out
    }

    /// The pids of every process in namespace `i`.
    fn pids(&self, i: usize) -> Vec<i32> {
        let pids = ip(&["netns", "pids", &self.names[i]]).unwrap_or_else(|e| panic!("{e}"));
        pids.split_whitespace()
            .map(|pid| pid.parse().unwrap_or_else(|e| panic!("pid {pid:?}: {e}")))
            .collect()
    }

    /// Bytes received so far on agent host `i`'s (1: b, 2: c) only link.
    fn rx_bytes(&self, i: usize) -> u64 {
        let link = &self.agent_links[i - 1];
        let out = ip(&[
            "-n",
            &self.names[i],
            "-s",
            "-j",
            "link",
            "show",
            "dev",
            link,
        ])
        .unwrap_or_else(|e| panic!("{e}"));
        let v: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{out}: {e}"));
        v[0]["stats64"]["rx"]["bytes"]
            .as_u64()
            .unwrap_or_else(|| panic!("no rx bytes in {out}"))
    }

    /// The pid of the child of host `i` (of the last `start`) whose command line `is`.
    fn child_pid(&self, i: usize, what: &str, is: impl Fn(&[String]) -> bool) -> u32 {
        let host = self.procs[self.procs.len() - 3 + i].pid();
        children_of(host)
            .into_iter()
            .find(|&pid| proc_cmdline(pid).is_some_and(|c| is(&c)))
            .unwrap_or_else(|| panic!("no {what} among host {i}'s children"))
    }

    /// Start a `pegsim-zenoh-peer eavesdrop` of run `run_id` on the evader's host (c), on
    /// `keys` (and `over`); it connects to the world's host like c's own processes.
    fn eavesdrop(&mut self, run_id: &str, keys: &str) -> ChildGuard {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &self.names[2]])
            .arg(bin("pegsim-zenoh-peer"))
            .args(["eavesdrop", "--run-id", run_id, "--keys", keys])
            .args(["--zenoh-connect", ENDPOINTS[2], "--idle-ms", "120000"]);
        ChildGuard::spawn(&format!("{run_id}-eavesdrop"), cmd, &self.log_dir)
    }

    /// The pid of the world (a child of host a).
    fn world_pid(&self) -> u32 {
        self.child_pid(0, "the world", |c| {
            c.first().is_some_and(|p| p.ends_with("pegsim-world"))
        })
    }

    /// The pid of the process on the pursuers' host (b) whose command line has `--id n`.
    fn pursuer_pid(&self, n: u8) -> u32 {
        self.child_pid(1, &format!("pursuer{n}"), |c| {
            c.windows(2)
                .any(|w| w[0] == "--id" && w[1] == n.to_string())
        })
    }
}

/// The one fault of host report `report`: `role`'s process `victim`, restarted; the fault.
#[track_caller]
fn the_one_restart<'r>(report: &'r Value, role: &str, victim: u32) -> &'r Value {
    let faults = report["faults"].as_array().expect("faults");
    assert_eq!(faults.len(), 1, "{report}");
    let fault = &faults[0];
    assert_eq!(fault["role"], role, "{report}");
    assert_eq!(fault["pid"].as_u64(), Some(u64::from(victim)), "{report}");
    assert!(fault["restarted_pid"].is_u64(), "not restarted: {report}");
    fault
}

/// Game flags of the restart tests: `pause`, every dead process restarted after 100 ms.
const PAUSE_AND_RESTART: [&str; 6] = [
    "--policy",
    "pause",
    "--restart",
    "always",
    "--backoff-ms",
    "100",
];

impl Drop for Hosts {
    fn drop(&mut self) {
        // The processes first (each guard kills its process group), then the namespaces.
        self.procs.clear();
        for name in &self.made {
            if let Err(e) = ip(&["netns", "del", name]) {
                eprintln!("cleaning up: {e}");
            }
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.log_dir);
        }
    }
}

/// (a) and (d): the game of `pegsim sim` for each seed, and the agent hosts receive only
/// their own keys: the evader's host at least its observations (2000 bytes a tick) but less
/// than those plus one ground truth (776) a tick, so neither ground truth nor another
/// agent's observations came over its link; the pursuers' host less than its three
/// observations and three team states plus one observation a tick.
#[test]
fn three_hosts_play_the_game_of_sim_and_agent_hosts_get_only_their_keys() {
    let mut hosts = Hosts::new("hosts-sim");
    for seed in [1u64, 2] {
        let run = unique_run_id(&format!("hosts-sim{seed}"));
        let before = [hosts.rx_bytes(1), hosts.rx_bytes(2)];
        hosts.start(&run, &["--seed", &seed.to_string()]);
        let [world, pursuers, evader] = hosts.finish();
        let after = [hosts.rx_bytes(1), hosts.rx_bytes(2)];
        let what = format!("seed {seed} across three namespaces");
        assert_same_game(&what, &world, &sim_json(seed));
        assert_eq!(world["transport"], "zenoh", "{world}");
        for (report, n) in [(&pursuers, 3), (&evader, 1)] {
            assert_eq!(
                report["processes"].as_array().map(Vec::len),
                Some(n),
                "{report}"
            );
            assert_eq!(
                report["faults"].as_array().map(Vec::len),
                Some(0),
                "{report}"
            );
        }
        let ticks = world["ticks"].as_u64().expect("ticks");
        let [b, c] = [after[0] - before[0], after[1] - before[1]];
        let (obs, truth, team) = (2000, 776, 2488);
        println!(
            "{what}: {ticks} ticks; received by the pursuers' host {b} B ({} B/tick), by the \
             evader's host {c} B ({} B/tick)",
            b / ticks,
            c / ticks
        );
        assert!(
            c >= ticks * obs && c < ticks * (obs + truth),
            "{what}: the evader's host received {c} bytes in {ticks} ticks"
        );
        assert!(
            b >= ticks * 3 * (obs + team) && b < ticks * (4 * obs + 3 * team),
            "{what}: the pursuers' host received {b} bytes in {ticks} ticks"
        );
    }
}

/// (b) A pursuer SIGKILLed on its host, under `pause`: its host restarts it there, the world
/// holds the clock (noticing through liveliness), and the game is the game of `pegsim sim`.
/// Also: each host's iceoryx2 state is its own.
#[test]
fn a_pursuer_killed_on_its_host_is_restarted_there_and_the_game_is_the_same() {
    let mut hosts = Hosts::new("hosts-kill");
    let run = unique_run_id("hosts-kill");
    let seed = 3;
    hosts.start(&run, &[&["--seed", "3"][..], &PAUSE_AND_RESTART].concat());
    // The world's host is in the test's own domain: follow its ground truth there.
    let mut truth = TruthMonitor::open(&run);
    truth.wait_tick(20, GAME);
    // Each host sees only its own nodes.
    let world_domain = domain().node_names();
    let pursuer_domain = hosts.domains[0].node_names();
    let node = |role: &str| format!("pegsim-{run}-{role}");
    assert!(
        world_domain.contains(&node("world")) && !world_domain.contains(&node("p2")),
        "the world's host lists {world_domain:?}"
    );
    assert!(
        pursuer_domain.contains(&node("p2")) && !pursuer_domain.contains(&node("world")),
        "the pursuers' host lists {pursuer_domain:?}"
    );
    let victim = hosts.pursuer_pid(2);
    send_signal(&[i64::from(victim)], Signal::Kill).unwrap_or_else(|e| panic!("{e}"));
    drop(truth);
    let [world, pursuers, _] = hosts.finish();
    assert_same_game("a pursuer killed across hosts", &world, &sim_json(seed));
    the_one_restart(&pursuers, "pursuer2", victim);
    assert_eq!(world["faults"].as_array().map(Vec::len), Some(0), "{world}");
    // The world saw it gone through liveliness, long before its 5 s deadline.
    let missed = world["missed_deadlines"]
        .as_array()
        .expect("missed_deadlines");
    assert!(
        !missed.is_empty(),
        "the world never missed pursuer2: {world}"
    );
    let waited = missed[0]["waited_ms"].as_f64().expect("waited_ms");
    println!("pursuer2 SIGKILLed in its namespace: the world noticed after {waited:.1} ms");
    assert!(waited < 1000.0, "noticed after {waited} ms: {world}");
}

/// A world SIGKILLed on its host under `pause --restart always`: its host restarts it there,
/// the restarted world resumes from its recording and listens on the same endpoint, the other
/// hosts' sessions reconnect to it and it sends each agent its observation again as soon as the
/// agent's subscription reaches it (what it put before that went to nobody), and the game is
/// the game of `pegsim sim`. The agent hosts see no fault of their own.
#[test]
fn a_world_killed_on_its_host_is_restarted_there_and_the_game_is_the_same() {
    let mut hosts = Hosts::new("hosts-reworld");
    let run = unique_run_id("hosts-reworld");
    let seed = 6;
    let seed_flag = seed.to_string();
    hosts.start(
        &run,
        &[&["--seed", &seed_flag][..], &PAUSE_AND_RESTART].concat(),
    );
    let mut truth = TruthMonitor::open(&run);
    truth.wait_tick(20, GAME);
    drop(truth);
    let victim = hosts.world_pid();
    send_signal(&[i64::from(victim)], Signal::Kill).unwrap_or_else(|e| panic!("{e}"));
    let [world, pursuers, evader] = hosts.finish();
    assert_same_game("a world killed across hosts", &world, &sim_json(seed));
    let fault = the_one_restart(&world, "world", victim);
    println!(
        "the world SIGKILLed in its namespace: restarted, back in the game after {} ms; the \
         restarted world missed {}",
        fault["recovery_ms"], world["missed_deadlines"]
    );
    // The restarted world found every agent within the tick: it missed no deadline.
    assert_eq!(
        world["missed_deadlines"].as_array().map(Vec::len),
        Some(0),
        "{world}"
    );
    for r in [&pursuers, &evader] {
        assert_eq!(r["faults"].as_array().map(Vec::len), Some(0), "{r}");
    }
}

/// (d) Enforced, not only scoped: a process on the evader's host that subscribes to ground
/// truth gets it — unless the world's host runs with the access control of
/// docs/examples/zenoh-acl-world.json5 (that file, its interface names replaced by a's veths),
/// under which it gets no ground truth at all, still every one of the evader's observations
/// (it was there and subscribed the whole game) and the game's end; the game is the one of
/// `pegsim sim` both times.
#[test]
fn the_world_hosts_access_control_keeps_ground_truth_from_an_agent_host_that_asks_for_it() {
    let mut hosts = Hosts::new("hosts-acl");
    let example = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("docs")
        .join("examples")
        .join("zenoh-acl-world.json5");
    let text =
        std::fs::read_to_string(&example).unwrap_or_else(|e| panic!("{}: {e}", example.display()));
    let placeholder = r#"["eth1", "eth2"]"#;
    assert!(
        text.contains(placeholder),
        "{}: no {placeholder}",
        example.display()
    );
    let acl = hosts.log_dir.join("acl.json5");
    let ours = text.replace(placeholder, &format!("{:?}", hosts.world_links));
    std::fs::write(&acl, ours).unwrap_or_else(|e| panic!("{}: {e}", acl.display()));
    let acl_flag = ["--zenoh-config", acl.to_str().expect("utf-8 path")];
    let seed = 1;
    for (guarded, own) in [(false, &[][..]), (true, &acl_flag[..])] {
        let run = unique_run_id(&format!("hosts-acl{}", u8::from(guarded)));
        let mut spy = hosts.eavesdrop(&run, "truth,obs/evader");
        let game = ["--seed", &seed.to_string()];
        hosts.start_host(0, &run, ROLES[0], own, &game);
        hosts.start_host(1, &run, ROLES[1], &[], &game);
        // The evader's host last, once the eavesdropper is connected to the world: the game
        // cannot begin before (the world waits for the evader), so no tick goes out before
        // the eavesdropper is there (it retries its connect with a back-off of up to 1 s).
        poll_until(
            std::time::Duration::from_secs(60),
            "the eavesdropper to see the world",
            || {
                let out = spy.stdout();
                if out.contains("world seen") {
                    Ok(())
                } else {
                    Err(out)
                }
            },
        );
        hosts.start_host(2, &run, ROLES[2], &[], &game);
        let [world, _, _] = hosts.finish();
        let what = if guarded {
            "with the ACL"
        } else {
            "without it"
        };
        assert_same_game(what, &world, &sim_json(seed));
        spy.expect_success(GAME, "the eavesdropper");
        let out = spy.stdout();
        let counts: std::collections::HashMap<&str, u64> = out
            .lines()
            .last()
            .unwrap_or("")
            .split_whitespace()
            .filter_map(|kv| kv.split_once('='))
            .map(|(k, v)| {
                (
                    k,
                    v.parse().unwrap_or_else(|e| panic!("{kv:?}: {e}", kv = v)),
                )
            })
            .collect();
        let ticks = world["ticks"].as_u64().expect("ticks");
        println!("{what}: a process on the evader's host got {counts:?} in {ticks} ticks");
        let n = |k: &str| {
            counts
                .get(k)
                .copied()
                .unwrap_or_else(|| panic!("no {k} in {out}"))
        };
        // Every observation of the evader (one a tick, and the game-over one): it was there.
        assert!(n("obs/evader") >= ticks, "{what}: {out}");
        assert_eq!(n("over"), 1, "{what}: {out}");
        if guarded {
            assert_eq!(n("truth"), 0, "{what}: ground truth reached c: {out}");
        } else {
            assert!(
                n("truth") >= ticks,
                "{what}: the control got no ground truth: {out}"
            );
        }
    }
}

/// (c) A whole agent host frozen under `stall` (every process in namespace b, its `pegsim host`
/// too, SIGSTOPped: a host that hangs, or loses power, without closing anything): the world
/// notices through Zenoh's lease that pursuers 1 and 2 vanished — before its 5 s deadline —
/// and plays on without them, waiting for them no more, so the game ends with the team of
/// pursuer 3 alone (on host c with the evader) and at most one missed deadline per frozen
/// robot (the two stop one after the other: one may answer a last tick the other does not).
#[test]
fn a_frozen_agent_host_under_stall_is_noticed_and_the_game_ends_with_a_smaller_team() {
    let mut hosts = Hosts::new("hosts-freeze");
    let run = unique_run_id("hosts-freeze");
    hosts.start_with(
        &run,
        ["world,coordinator", "pursuer1,pursuer2", "pursuer3,evader"],
        &["--seed", "2", "--policy", "stall", "--restart", "never"],
    );
    let mut truth = TruthMonitor::open(&run);
    truth.wait_tick(20, GAME);
    drop(truth);
    let frozen = hosts.pids(1);
    assert!(frozen.len() >= 3, "host b runs {frozen:?}");
    let targets: Vec<i64> = frozen.iter().map(|&p| i64::from(p)).collect();
    send_signal(&targets, Signal::Stop).unwrap_or_else(|e| panic!("{e}"));
    let reports = hosts.finish_hosts(&[0, 2]);
    let world = &reports[0];
    assert!(world["outcome"].is_string(), "{world}");
    let missed = world["missed_deadlines"]
        .as_array()
        .expect("missed_deadlines");
    let ticks = world["ticks"].as_u64().expect("ticks");
    println!(
        "host b frozen: the world missed {} then played {} ticks without them; tick wall time {}",
        serde_json::to_string(missed).unwrap_or_default(),
        world["played_without"],
        world["tick_wall_us"]
    );
    assert!(
        (1..=2).contains(&missed.len()),
        "the world waited for the frozen host more than once per robot: {world}"
    );
    for p in ["p1", "p2"] {
        // The tick at which the world missed it, through the lease, before its deadline.
        let first = missed
            .iter()
            .find(|m| {
                m["missing"]
                    .as_array()
                    .is_some_and(|w| w.iter().any(|n| n == p))
            })
            .unwrap_or_else(|| panic!("the world never missed {p}: {world}"));
        let waited = first["waited_ms"].as_f64().expect("waited_ms");
        assert!(
            waited < 5000.0,
            "{p} noticed after {waited} ms, not through the lease (deadline 5000 ms): {world}"
        );
        // From then on every tick without it, up to the last (which has no commands, or has).
        let at = first["tick"].as_u64().expect("tick");
        let n = world["played_without"][p].as_u64().expect("played_without");
        assert!(
            (ticks - at - 1..=ticks - at).contains(&n),
            "{p}, missed at tick {at} of {ticks}, was played without {n} times: {world}"
        );
    }
    // (A record names who had not answered when the world noticed the loss: when p1 vanishes
    // a tick after p2, p3 may simply not have answered yet, a few ms into that tick; only
    // `played_without` says who was not waited for.)
    for p in ["p3", "evader"] {
        assert_eq!(world["played_without"][p].as_u64(), Some(0), "{world}");
    }
    assert_eq!(
        reports[1]["faults"].as_array().map(Vec::len),
        Some(0),
        "{}",
        reports[1]
    );
}

/// SIGTERM to the world's host mid-game: it and its processes are gone within a second (exit
/// 128 + 15), the world's last word (`over`, and game-over observations) ends the other two
/// hosts cleanly, and no process is left in any namespace.
#[test]
fn a_signalled_world_host_ends_within_a_second_and_the_other_hosts_follow() {
    let mut hosts = Hosts::new("hosts-term");
    let run = unique_run_id("hosts-term");
    hosts.start(&run, &["--seed", "4"]);
    let mut truth = TruthMonitor::open(&run);
    truth.wait_tick(10, GAME);
    drop(truth);
    let at = hosts.procs.len() - 3;
    let started = std::time::Instant::now();
    send_signal(&[i64::from(hosts.procs[at].pid())], Signal::Term)
        .unwrap_or_else(|e| panic!("{e}"));
    let status = hosts.procs[at].expect_exit(GAME, "the world's host after SIGTERM");
    let took = started.elapsed();
    assert_eq!(status.code(), Some(128 + 15), "{status:?}");
    println!(
        "world's host SIGTERMed: ended after {:.0} ms",
        took.as_secs_f64() * 1e3
    );
    assert!(took.as_secs_f64() < 1.0, "ended after {took:?}");
    assert!(hosts.pids(0).is_empty(), "left in a: {:?}", hosts.pids(0));
    let reports = hosts.finish_hosts(&[1, 2]);
    for r in &reports {
        assert_eq!(r["faults"].as_array().map(Vec::len), Some(0), "{r}");
    }
    for i in 1..3 {
        assert!(
            hosts.pids(i).is_empty(),
            "left in host {i}: {:?}",
            hosts.pids(i)
        );
    }
}

/// The world SIGKILLed on its host (no restarts): its host fails at once, and the hosts
/// without it, which never get the world's last word, see its liveliness token gone, give it
/// the tick deadline to come back, and fail saying why; nothing is left in any namespace.
#[test]
fn a_killed_world_ends_every_host_without_orphans() {
    let mut hosts = Hosts::new("hosts-world");
    let run = unique_run_id("hosts-world");
    hosts.start(&run, &["--seed", "5", "--deadline-ms", "2000"]);
    let mut truth = TruthMonitor::open(&run);
    truth.wait_tick(10, GAME);
    drop(truth);
    let world = hosts.world_pid();
    send_signal(&[i64::from(world)], Signal::Kill).unwrap_or_else(|e| panic!("{e}"));
    let at = hosts.procs.len() - 3;
    for i in 0..3 {
        let p = &mut hosts.procs[at + i];
        let status = p.expect_exit(GAME, "a host after its world was killed");
        assert_eq!(
            status.code(),
            Some(1),
            "host {i}: {status:?}\n{}",
            p.stderr()
        );
        if i > 0 {
            // Usually the host's own verdict; on a loaded machine one of its agents may give
            // up first (and the host fails on that). Either way the host fails, saying why.
            let why = p.stderr();
            let last = why
                .lines()
                .rfind(|l| l.starts_with("pegsim: "))
                .unwrap_or("");
            println!("host {i} after the world was killed: {last}");
            assert!(!last.is_empty(), "host {i} failed saying nothing: {why}");
        }
    }
    for i in 0..3 {
        assert!(
            hosts.pids(i).is_empty(),
            "left in host {i}: {:?}",
            hosts.pids(i)
        );
    }
}
