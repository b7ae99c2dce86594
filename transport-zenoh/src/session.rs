//! The Zenoh session of a pegsim process, from its flags: `--zenoh-listen tcp/ADDR:PORT` and
//! `--zenoh-connect tcp/ADDR:PORT` (each repeatable), `--zenoh-config FILE` (Zenoh's own json5).
//!
//! The session starts from the config file (or Zenoh's defaults: peer mode), then pegsim's own
//! defaults fill what the file does not set ([`PEGSIM_DEFAULTS`]: multicast scouting off, so
//! that a run only meets the hosts it is told about; quick connection retries, so that a
//! process started before its peer finds it within a second; a lease of [`LEASE_MS`], so that
//! a host lost without a word is noticed before the tick deadline; sending queues of 16
//! batches a priority, so that a push on pegsim's one Zenoh worker does not wait for itself),
//! then the endpoint flags replace the file's endpoint lists. Bad endpoints or files are errors naming the flag, never panics.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use zenoh::{Config, Session, Wait};

use crate::error::ZenohError;

/// pegsim's lease (`transport/link/tx/lease`), ms: how long a link may stay silent before
/// Zenoh closes it and the peer's liveliness tokens disappear. Zenoh's own default (10 s) is
/// twice the default tick deadline (5 s), so a host lost without closing its connections
/// (power, cable) would only be seen as a missed deadline. 2 s is well inside the deadline,
/// and with [`KEEP_ALIVE`] keep-alives per lease (one every 500 ms) a link is only dropped
/// after four keep-alives in a row are lost: a loaded machine or a short hiccup (tens of ms)
/// does not drop a live peer. Shorter deadlines (`--deadline-ms` below the lease) are noticed
/// by the deadline first; set a shorter lease in a `--zenoh-config` file for them.
pub const LEASE_MS: u64 = 2000;

/// Keep-alive messages per lease (`transport/link/tx/keep_alive`; Zenoh's default is 4 too,
/// set here so that the pair is pegsim's choice as a whole).
pub const KEEP_ALIVE: u64 = 4;

/// pegsim's settings where the config file has none: (key path, json5 value).
pub const PEGSIM_DEFAULTS: [(&str, &str); 5] = [
    // Only the endpoints a run is given: no multicast discovery of whatever else is on the LAN.
    ("scouting/multicast/enabled", "false"),
    // Zenoh retries a connect after 1 s, 2 s, 4 s; a run's processes start within milliseconds
    // of each other, so retry sooner.
    (
        "connect/retry",
        "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2 }",
    ),
    // A lost host noticed within the tick deadline (see LEASE_MS); both sides of a link
    // should agree, and every pegsim process has these.
    ("transport/link/tx/lease", "2000"),
    ("transport/link/tx/keep_alive", "4"),
    // Room for 16 batches a priority, Zenoh's most, against its 2. With pegsim's thread layout
    // (one worker: `crate::runtime`) a push from a callback (an agent answers in its callback)
    // or from Zenoh's own receiving task into a full queue waits for the sending task, which
    // runs on that same worker: the session stood still until the push gave up (5 s) and
    // Zenoh closed the link. With 2 batches (a message each, as pegsim's are express) that
    // happened at a game's start in 2-3 of 20 games; with 16, in none of 20.
    (
        "transport/link/tx/queue/size",
        "{ control: 16, real_time: 16, interactive_high: 16, interactive_low: 16, \
           data_high: 16, data: 16, data_low: 16, background: 16 }",
    ),
];

const LISTEN: &str = "--zenoh-listen";
const CONNECT: &str = "--zenoh-connect";
const CONFIG: &str = "--zenoh-config";

/// A TCP endpoint `tcp/ADDR:PORT` (the only link this build of Zenoh has), checked when the
/// flag is parsed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint(String);

impl Endpoint {
    /// The endpoint as Zenoh reads it.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The port (0 asks the system for a free one when listening).
    pub fn port(&self) -> u16 {
        split_port(address_part(&self.0)).map_or(0, |(_, p)| p)
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// `ADDR:PORT` of `tcp/ADDR:PORT?metadata#config` (Zenoh's endpoint syntax).
fn address_part(endpoint: &str) -> &str {
    let rest = endpoint.strip_prefix("tcp/").unwrap_or(endpoint);
    rest.split(['?', '#']).next().unwrap_or(rest)
}

fn split_port(address: &str) -> Option<(&str, u16)> {
    let (host, port) = address.rsplit_once(':')?;
    Some((host, port.parse().ok()?))
}

impl FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Endpoint, String> {
        if !s.starts_with("tcp/") {
            return Err(format!(
                "{s:?} is not tcp/ADDR:PORT (this build of Zenoh has the TCP link only)"
            ));
        }
        let address = address_part(s);
        let Some((host, _)) = split_port(address) else {
            return Err(format!(
                "{s:?}: {address:?} is not ADDR:PORT with a port 0-65535"
            ));
        };
        let host_ok = if let Some(v6) = host.strip_prefix('[') {
            v6.strip_suffix(']')
                .is_some_and(|h| h.parse::<std::net::Ipv6Addr>().is_ok())
        } else {
            !host.is_empty() && !host.contains(['[', ']', '/', ' '])
        };
        if !host_ok {
            return Err(format!("{s:?}: {host:?} is not a host name or IP address"));
        }
        zenoh::config::EndPoint::from_str(s).map_err(|e| format!("{s:?}: {e}"))?;
        Ok(Endpoint(s.to_string()))
    }
}

/// The Zenoh flags of a pegsim process (flatten into its clap arguments).
#[derive(clap::Args, Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohArgs {
    /// Listen for the run's other processes on this endpoint, tcp/ADDR:PORT (repeatable; port
    /// 0: any free port). Without it Zenoh listens on tcp/[::]:0.
    #[arg(long = "zenoh-listen", value_name = "tcp/ADDR:PORT")]
    pub listen: Vec<Endpoint>,
    /// Connect to another process or Zenoh router at tcp/ADDR:PORT (repeatable).
    #[arg(long = "zenoh-connect", value_name = "tcp/ADDR:PORT")]
    pub connect: Vec<Endpoint>,
    /// Zenoh's own json5 configuration file; the endpoint flags replace its endpoint lists,
    /// and pegsim's defaults (multicast scouting off, ...) apply where it says nothing.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl ZenohArgs {
    /// Flags for a session that listens on `listen` (tests, launchers).
    pub fn listening(listen: &str) -> Result<ZenohArgs, ZenohError> {
        Ok(ZenohArgs {
            listen: vec![endpoint(LISTEN, listen)?],
            ..ZenohArgs::default()
        })
    }

    /// Flags for a session that connects to `connect`.
    pub fn connecting(connect: &str) -> Result<ZenohArgs, ZenohError> {
        Ok(ZenohArgs {
            connect: vec![endpoint(CONNECT, connect)?],
            ..ZenohArgs::default()
        })
    }

    /// The flags as a command line (for a child process, and for errors).
    pub fn to_args(&self) -> Vec<String> {
        let mut out = Vec::new();
        for e in &self.listen {
            out.extend([LISTEN.to_string(), e.to_string()]);
        }
        for e in &self.connect {
            out.extend([CONNECT.to_string(), e.to_string()]);
        }
        if let Some(f) = &self.config {
            out.extend([CONFIG.to_string(), f.display().to_string()]);
        }
        out
    }

    /// The Zenoh configuration these flags give.
    pub fn config(&self) -> Result<Config, ZenohError> {
        let (mut config, file_sets) = match &self.config {
            Some(path) => load_file(path)?,
            None => (Config::default(), Box::new(|_: &str| false) as FileSets),
        };
        for (key, value) in PEGSIM_DEFAULTS {
            if !file_sets(key) {
                config
                    .insert_json5(key, value)
                    .map_err(|e| ZenohError::Open {
                        flags: format!("pegsim default {key}: {value}"),
                        source: e,
                    })?;
            }
        }
        for (flag, key, endpoints) in [
            (LISTEN, "listen/endpoints", &self.listen),
            (CONNECT, "connect/endpoints", &self.connect),
        ] {
            if endpoints.is_empty() {
                continue;
            }
            let list: Vec<&str> = endpoints.iter().map(Endpoint::as_str).collect();
            let json = format!("{list:?}");
            config
                .insert_json5(key, &json)
                .map_err(|e| ZenohError::Flag {
                    flag,
                    value: list.join(" "),
                    reason: e.to_string(),
                })?;
        }
        Ok(config)
    }

    /// Open the session (Zenoh's blocking API; Zenoh runs its own threads, as `ZENOH_RUNTIME`
    /// says, pegsim's layout when it is not set: [`crate::runtime`]).
    pub fn open(&self) -> Result<Session, ZenohError> {
        let config = self.config()?;
        crate::runtime::prepare()?;
        zenoh::open(config)
            .wait()
            .map_err(|source| ZenohError::Open {
                flags: self.describe(),
                source,
            })
    }

    fn describe(&self) -> String {
        let args = self.to_args();
        if args.is_empty() {
            return "no --zenoh-* flags: Zenoh's defaults".to_string();
        }
        let mut out = String::new();
        for pair in args.chunks(2) {
            let _ = write!(
                out,
                "{}{}",
                if out.is_empty() { "" } else { " " },
                pair.join(" ")
            );
        }
        out
    }
}

fn endpoint(flag: &'static str, value: &str) -> Result<Endpoint, ZenohError> {
    value.parse().map_err(|reason| ZenohError::Flag {
        flag,
        value: value.to_string(),
        reason,
    })
}

/// Whether the config file itself sets a key path.
type FileSets = Box<dyn Fn(&str) -> bool>;

/// Zenoh's config from `path`, and which keys (`a/b/c`) the file itself sets.
fn load_file(path: &Path) -> Result<(Config, FileSets), ZenohError> {
    let bad = |reason: String| ZenohError::Flag {
        flag: CONFIG,
        value: path.display().to_string(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
    let tree: serde_json::Value =
        json5::from_str(&text).map_err(|e| bad(format!("not json5: {e}")))?;
    if !tree.is_object() {
        return Err(bad("not a json5 object".to_string()));
    }
    let config =
        Config::from_json5(&text).map_err(|e| bad(format!("not a Zenoh configuration: {e}")))?;
    let sets = move |key: &str| {
        key.split('/')
            .try_fold(&tree, |node, part| node.get(part))
            .is_some()
    };
    Ok((config, Box::new(sets)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Cli {
        #[command(flatten)]
        zenoh: ZenohArgs,
    }

    fn parse(args: &[&str]) -> Result<ZenohArgs, String> {
        Cli::try_parse_from(std::iter::once("prog").chain(args.iter().copied()))
            .map(|c| c.zenoh)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn endpoints_parse_and_repeat() {
        let a = parse(&[
            "--zenoh-listen",
            "tcp/127.0.0.1:7447",
            "--zenoh-connect",
            "tcp/10.77.0.1:7447",
            "--zenoh-connect",
            "tcp/[::1]:0",
            "--zenoh-connect",
            "tcp/robot-3.local:7447",
        ])
        .expect("parses");
        assert_eq!(a.listen.len(), 1);
        assert_eq!(a.listen[0].port(), 7447);
        assert_eq!(a.connect.len(), 3);
        assert_eq!(a.connect[1].as_str(), "tcp/[::1]:0");
        // The flags round-trip through a child's command line.
        let argv: Vec<String> = a.to_args();
        let refs: Vec<&str> = argv.iter().map(String::as_str).collect();
        assert_eq!(parse(&refs).expect("again"), a);
    }

    #[test]
    fn bad_endpoints_are_errors_naming_the_flag() {
        for (flag, value, part) in [
            ("--zenoh-listen", "127.0.0.1:7447", "tcp/ADDR:PORT"),
            ("--zenoh-listen", "udp/127.0.0.1:7447", "TCP link only"),
            ("--zenoh-connect", "tcp/127.0.0.1", "ADDR:PORT"),
            ("--zenoh-connect", "tcp/127.0.0.1:70000", "port 0-65535"),
            ("--zenoh-connect", "tcp/:7447", "host name or IP"),
            ("--zenoh-connect", "tcp/[nope]:7447", "host name or IP"),
        ] {
            let e = parse(&[flag, value]).expect_err(value);
            assert!(e.contains(flag) && e.contains(part), "{value}: {e}");
        }
        let e = ZenohArgs::connecting("tcp/x").expect_err("no port");
        assert!(e.to_string().starts_with("--zenoh-connect tcp/x:"), "{e}");
    }

    fn file(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pegsim-zenoh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        path
    }

    fn with_file(path: PathBuf) -> ZenohArgs {
        ZenohArgs {
            config: Some(path),
            ..ZenohArgs::default()
        }
    }

    fn multicast(c: &Config) -> String {
        c.get_json("scouting/multicast/enabled").expect("key")
    }

    #[test]
    fn multicast_scouting_is_off_unless_the_file_turns_it_on() {
        let plain = ZenohArgs::default().config().expect("config");
        assert_eq!(multicast(&plain), "false");
        let retry = plain.get_json("connect/retry").expect("key");
        assert!(retry.contains("100"), "{retry}");
        let on = file(
            "on.json5",
            "{ scouting: { multicast: { enabled: true } }, // a comment\n}",
        );
        assert_eq!(multicast(&with_file(on).config().expect("config")), "true");
        // A file that sets other things keeps pegsim's default, and the flags replace its
        // endpoints.
        let other = file(
            "other.json5",
            "{ mode: 'peer', listen: { endpoints: ['tcp/127.0.0.1:9'] } }",
        );
        let mut args = with_file(other);
        args.listen = vec!["tcp/127.0.0.1:0".parse().expect("endpoint")];
        let c = args.config().expect("config");
        assert_eq!(multicast(&c), "false");
        let listen = c.get_json("listen/endpoints").expect("key");
        assert!(
            listen.contains("127.0.0.1:0") && !listen.contains(":9\""),
            "{listen}"
        );
    }

    fn lease(c: &Config) -> (String, String) {
        (
            c.get_json("transport/link/tx/lease").expect("lease"),
            c.get_json("transport/link/tx/keep_alive")
                .expect("keep_alive"),
        )
    }

    #[test]
    fn the_lease_is_pegsims_unless_the_file_sets_it() {
        // The constants and the json5 values say the same.
        let defaults: std::collections::HashMap<_, _> = PEGSIM_DEFAULTS.into_iter().collect();
        assert_eq!(defaults["transport/link/tx/lease"], LEASE_MS.to_string());
        assert_eq!(
            defaults["transport/link/tx/keep_alive"],
            KEEP_ALIVE.to_string()
        );
        // Zenoh's own default differs, so the assertion below shows pegsim's applied.
        assert_ne!(lease(&Config::default()).0, LEASE_MS.to_string());
        let plain = ZenohArgs::default().config().expect("config");
        assert_eq!(lease(&plain), ("2000".to_string(), "4".to_string()));
        // A file that sets other transport keys keeps pegsim's lease...
        let other = file(
            "lease-other.json5",
            "{ transport: { link: { tx: { batch_size: 8192 } } } }",
        );
        assert_eq!(
            lease(&with_file(other).config().expect("config")),
            ("2000".to_string(), "4".to_string())
        );
        // ...and one that sets the lease (or the keep-alive) wins, each key on its own.
        let own = file(
            "lease-own.json5",
            "{ transport: { link: { tx: { lease: 750 } } } }",
        );
        assert_eq!(
            lease(&with_file(own).config().expect("config")),
            ("750".to_string(), "4".to_string())
        );
        let both = file(
            "lease-both.json5",
            "{ transport: { link: { tx: { lease: 10000, keep_alive: 8 } } } }",
        );
        assert_eq!(
            lease(&with_file(both).config().expect("config")),
            ("10000".to_string(), "8".to_string())
        );
    }

    /// The data queue's size as Zenoh reads the configuration.
    fn data_queue(c: &Config) -> String {
        c.get_json("transport/link/tx/queue/size/data")
            .expect("queue size")
    }

    #[test]
    fn the_sending_queues_are_pegsims_unless_the_file_sets_them() {
        // Zenoh's own default differs, so the assertions below show pegsim's applied.
        assert_eq!(data_queue(&Config::default()), "2");
        let plain = ZenohArgs::default().config().expect("config");
        assert_eq!(data_queue(&plain), "16");
        assert_eq!(
            plain
                .get_json("transport/link/tx/queue/size/control")
                .expect("queue size"),
            "16"
        );
        let own = file(
            "queues-own.json5",
            "{ transport: { link: { tx: { queue: { size: { data: 4 } } } } } }",
        );
        assert_eq!(data_queue(&with_file(own).config().expect("config")), "4");
    }

    #[test]
    fn bad_files_are_errors_naming_the_flag() {
        let missing = std::env::temp_dir().join("pegsim-zenoh-no-such-file.json5");
        for (path, part) in [
            (missing, "cannot read it"),
            (file("broken.json5", "{ mode: "), "not json5"),
            (file("list.json5", "[1, 2]"), "not a json5 object"),
            (
                file("mode.json5", "{ mode: 'banana' }"),
                "not a Zenoh configuration",
            ),
        ] {
            let e = with_file(path.clone()).config().expect_err("refused");
            let text = e.to_string();
            assert!(
                text.starts_with("--zenoh-config ") && text.contains(part),
                "{}: {text}",
                path.display()
            );
        }
    }

    #[test]
    fn a_listen_address_this_host_lacks_fails_to_open_naming_the_flag() {
        // 192.0.2.1 is TEST-NET-1: never an address of this host.
        let e = ZenohArgs::listening("tcp/192.0.2.1:7447")
            .expect("parses")
            .open()
            .expect_err("cannot bind");
        let text = e.to_string();
        assert!(text.contains("--zenoh-listen tcp/192.0.2.1:7447"), "{text}");
    }
}
