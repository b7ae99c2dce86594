//! The exchange and liveliness across two Linux network namespaces joined by a veth pair, as
//! two hosts on one machine: 10.77.0.1/24 in the first, 10.77.0.2/24 in the second (private
//! addresses inside namespaces this test made, with names unique to the test). The namespaces,
//! and the veth pair with them, are removed when the test ends, also when it fails. Needs root
//! and `ip netns`; without them the test fails saying so (it never passes silently).

mod support;

use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use support::{args, field, run_id, Proc, PEER};

/// Two namespaces joined by a veth pair; deleted on drop (which deletes the veth pair too).
struct Hosts {
    names: Vec<String>,
    links: [String; 2],
}

fn ip(args: &[&str]) -> Result<(), String> {
    // `ip` missing on a fresh machine: the project's own script installs iproute2.
    static TOOLS: std::sync::Once = std::sync::Once::new();
    TOOLS.call_once(|| {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/system-tools.sh");
        let _ = Command::new(script).status();
    });
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run `ip`: {e} (this test needs iproute2 and root)"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed: {} (this test needs root and network namespaces)",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Hosts {
    const ADDRS: [&'static str; 2] = ["10.77.0.1", "10.77.0.2"];

    fn new() -> Hosts {
        static N: AtomicU32 = AtomicU32::new(0);
        let tag = format!(
            "{}{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        );
        let mut hosts = Hosts {
            names: Vec::new(),
            links: [format!("vz{tag}a"), format!("vz{tag}b")],
        };
        if let Err(e) = hosts.build(&tag) {
            panic!("cannot make the test's network namespaces: {e}");
        }
        hosts
    }

    fn build(&mut self, tag: &str) -> Result<(), String> {
        for side in ["a", "b"] {
            let name = format!("pz{tag}{side}");
            ip(&["netns", "add", &name])?;
            self.names.push(name);
        }
        let [a, b] = [&self.names[0], &self.names[1]];
        let [la, lb] = [&self.links[0], &self.links[1]];
        ip(&[
            "link", "add", la, "netns", a, "type", "veth", "peer", "name", lb, "netns", b,
        ])?;
        for (ns, link, addr) in [(a, la, Self::ADDRS[0]), (b, lb, Self::ADDRS[1])] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", link])?;
            ip(&["-n", ns, "link", "set", link, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(())
    }

    /// The test peer inside namespace `i` (0 or 1).
    fn peer(&self, i: usize, name: &str, peer_args: &[String]) -> Proc {
        let mut full = vec!["netns".to_string(), "exec".into(), self.names[i].clone()];
        full.push(PEER.into());
        full.extend(peer_args.iter().cloned());
        Proc::start(name, "ip", &full)
    }

    /// The test peer `role` of run `run` inside namespace `i`, connected to namespace 0's
    /// listening peer ([`endpoint`]`(0)`), with `extra` arguments.
    fn connected_peer(&self, i: usize, name: &str, role: &str, run: &str, extra: &[&str]) -> Proc {
        let listen = endpoint(0);
        self.peer(
            i,
            name,
            &args(role, run, &["--zenoh-connect", &listen], extra),
        )
    }

    /// The test peer's `world` of run `run` in namespace 0, listening on [`endpoint`]`(0)`,
    /// with `extra` arguments.
    fn world(&self, run: &str, extra: &[&str]) -> Proc {
        let listen = endpoint(0);
        self.peer(
            0,
            "world",
            &args("world", run, &["--zenoh-listen", &listen], extra),
        )
    }

    /// Take namespace `i`'s end of the link down: its host is lost without a word.
    fn cut(&self, i: usize) {
        if let Err(e) = ip(&["-n", &self.names[i], "link", "set", &self.links[i], "down"]) {
            panic!("{e}");
        }
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for name in &self.names {
            if let Err(e) = ip(&["netns", "del", name]) {
                eprintln!("cleaning up: {e}");
            }
        }
    }
}

fn endpoint(i: usize) -> String {
    format!("tcp/{}:7447", Hosts::ADDRS[i])
}

#[test]
fn commands_and_observations_cross_two_network_namespaces() {
    let hosts = Hosts::new();
    let run = run_id("ns");
    let mut agent = hosts.connected_peer(1, "agent", "agent", &run, &["--agent", "0"]);
    let mut world = hosts.world(&run, &["--agent", "0", "--ticks", "200"]);
    let (status, summary) = world.finish(Duration::from_secs(60));
    assert!(status.success(), "world failed: {summary}");
    assert_eq!(field(&summary, "counter"), Some(200), "{summary}");
    let (status, last) = agent.finish(Duration::from_secs(20));
    assert!(status.success(), "agent failed: {last}");
    println!("zenoh across two namespaces (veth), 200 ticks: {summary}");
}

/// Watch `role` from namespace 0 while namespace 1 holds its token; `fault` ends it; returns
/// how long the watcher took to report it gone.
fn detect(hosts: &Hosts, zenoh_config: Option<&str>, fault: impl FnOnce(&mut Proc)) -> Duration {
    let run = run_id("nsl");
    let listen = endpoint(0);
    let mut extra = Vec::new();
    if let Some(path) = zenoh_config {
        extra = vec!["--zenoh-config", path];
    }
    let mut watch_flags = vec!["--zenoh-listen", &listen];
    watch_flags.extend(&extra);
    let watcher = hosts.peer(
        0,
        "watcher",
        &args("watch", &run, &watch_flags, &["--role", "pursuer1"]),
    );
    let mut alive_flags = vec!["--zenoh-connect", &listen];
    alive_flags.extend(&extra);
    let mut alive = hosts.peer(
        1,
        "pursuer1",
        &args("alive", &run, &alive_flags, &["--role", "pursuer1"]),
    );
    let seen = watcher.line(Duration::from_secs(30));
    assert_eq!(seen.as_deref(), Some("appeared pursuer1"));
    let start = Instant::now();
    fault(&mut alive);
    let gone = watcher.line(Duration::from_secs(15));
    let took = start.elapsed();
    assert_eq!(gone.as_deref(), Some("gone pursuer1"), "after {took:?}");
    took
}

#[test]
fn a_sigkilled_process_in_another_namespace_is_seen_gone() {
    let hosts = Hosts::new();
    let took = detect(&hosts, None, Proc::kill);
    println!(
        "liveliness across namespaces: SIGKILLed peer seen gone after {:.2} ms",
        took.as_secs_f64() * 1e3
    );
}

/// pegsim's own lease (no config file): a host cut off is seen gone within the default tick
/// deadline (5 s), after about the lease (2 s), not Zenoh's 10 s.
#[test]
fn a_lost_host_is_seen_gone_within_the_deadline_with_pegsims_lease() {
    let hosts = Hosts::new();
    let took = detect(&hosts, None, |_| hosts.cut(1));
    let lease = Duration::from_millis(pegsim_zenoh::session::LEASE_MS);
    assert!(
        took >= lease / 2 && took < Duration::from_secs(5),
        "cut-off host seen gone after {took:?} (lease {lease:?}, deadline 5 s)"
    );
    println!(
        "liveliness across namespaces: host cut off (link down) seen gone after {:.0} ms \
         (pegsim's default lease {} ms)",
        took.as_secs_f64() * 1e3,
        lease.as_millis()
    );
}

#[test]
fn a_lost_host_is_seen_gone_when_the_lease_runs_out() {
    let hosts = Hosts::new();
    // A 1 s lease (Zenoh's default is 10 s), given the way users would: a config file.
    let dir = std::env::temp_dir().join(run_id("lease"));
    std::fs::create_dir_all(&dir).expect("dir");
    let config = dir.join("lease.json5");
    std::fs::write(
        &config,
        "// pegsim test: lose a silent host within about a second\n\
         { transport: { link: { tx: { lease: 1000, keep_alive: 4 } } } }\n",
    )
    .expect("config");
    let path = config.display().to_string();
    // The link goes down: no FIN, no RST, the process lives on; only the lease notices.
    let took = detect(&hosts, Some(&path), |_| hosts.cut(1));
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "liveliness across namespaces: host cut off (link down) seen gone after {:.0} ms \
         (lease 1000 ms)",
        took.as_secs_f64() * 1e3
    );
}

/// A host lost without a word does not hold up the others for long: a world and an agent in
/// namespace 0 play tick after tick while a third process in namespace 1, connected to the
/// world, loses its link. The world notices when the lease runs out and closes that link; the
/// exchange with the agent must go on meanwhile (its longest round trip under the lease). Zenoh
/// closes the lost link on a runtime worker, and pegsim runs Zenoh on one worker
/// (`src/runtime.rs`): with Zenoh's TCP linger of 10 s that worker blocked in `close(2)` and
/// the whole session stood still (10.0-10.2 s, over 20 s with two links to the lost host);
/// pegsim's build closes links at once (and without that keeps Zenoh's layout, under which the
/// test passes too: `tests/runtime.rs` checks the build). With one worker and a 10 s linger it
/// fails (22 s).
#[test]
fn a_lost_host_does_not_hold_up_the_others() {
    let hosts = Hosts::new();
    let run = run_id("nsh");
    let lease = Duration::from_millis(pegsim_zenoh::session::LEASE_MS);
    // Long enough to span the cut, the lease and the link's close after it.
    let play_ms = (3 * lease).as_millis().to_string();
    let mut world = hosts.world(
        &run,
        &["--agent", "1", "--ticks", "0", "--for-ms", &play_ms],
    );
    let bystander = hosts.connected_peer(1, "pursuer2", "alive", &run, &["--role", "pursuer2"]);
    let up = bystander.line(Duration::from_secs(30));
    assert!(
        up.as_deref().is_some_and(|l| l.starts_with("alive")),
        "the bystander did not come up: {up:?}"
    );
    let mut agent = hosts.connected_peer(0, "agent", "agent", &run, &["--agent", "1"]);
    let playing = world.line(Duration::from_secs(30));
    assert_eq!(
        playing.as_deref(),
        Some("playing"),
        "the world did not start"
    );
    hosts.cut(1);
    let (status, summary) = world.finish(Duration::from_secs(60));
    assert!(status.success(), "world failed: {summary}");
    let longest = Duration::from_micros(field(&summary, "rtt_max_us").expect(&summary));
    assert!(
        longest < lease,
        "a round trip took {longest:?} while another host was lost (lease {lease:?}): {summary}"
    );
    let (status, last) = agent.finish(Duration::from_secs(20));
    assert!(status.success(), "agent failed: {last}");
    println!("zenoh, a host lost beside a running exchange: {summary}");
}
