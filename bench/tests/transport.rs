//! End to end: the runner starts the real peer process and measures tiny matrices. Only the
//! shape and sanity of the results is asserted, never a speed.

use std::path::PathBuf;

use pegsim_bench::{
    run, svg_latency_vs_payload, table, LatencyStats, Mode, Transport, TransportBenchConfig,
    TransportResult, Wait,
};

/// Set in a test's own re-run of this binary (the test's name): the body runs there.
const CHILD: &str = "PEGSIM_BENCH_TEST_CHILD";

/// Run `body` in an iceoryx2 domain of its own, like every test's: this test binary is run
/// again for the one test, with `PEGSIM_IOX2_DOMAIN` set (the benchmark's in-process side and
/// the peers it starts read it when they open their nodes, once per process).
fn in_own_domain(test: &str, body: impl FnOnce()) {
    if std::env::var(CHILD).as_deref() == Ok(test) {
        body();
        return;
    }
    let domain = pegsim_transport::Domain::scratch("bench");
    let (var, prefix) = domain.env();
    let out = std::process::Command::new(std::env::current_exe().expect("test binary"))
        .args([test, "--exact", "--test-threads=1"])
        .env(CHILD, test)
        .env(var, prefix)
        .output()
        .expect("re-run the test binary");
    assert!(
        out.status.success(),
        "{test} in its own domain failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // The re-run must have run the test, not filtered it out.
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("1 passed"),
        "{test}: the re-run ran no test:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

fn peer() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_pegsim-bench-peer"))
}

fn sane(s: &LatencyStats, samples: usize, what: &str) {
    assert_eq!(s.count, samples as u64, "{what}: count");
    assert!(s.min_ns > 0, "{what}: min {s:?}");
    assert!(s.min_ns <= s.p50_ns, "{what}: {s:?}");
    assert!(s.p50_ns <= s.p90_ns, "{what}: {s:?}");
    assert!(s.p90_ns <= s.p99_ns, "{what}: {s:?}");
    assert!(s.p99_ns <= s.p999_ns, "{what}: {s:?}");
    assert!(s.p999_ns <= s.max_ns, "{what}: {s:?}");
    assert!(
        s.mean_ns > 0.0 && s.mean_ns <= s.max_ns as f64,
        "{what}: {s:?}"
    );
}

fn check_rows(cfg: &TransportBenchConfig, rows: &[TransportResult]) {
    assert_eq!(rows.len(), cfg.cases());
    let mut i = 0;
    for &t in &cfg.transports {
        for &w in &cfg.waits {
            for &m in &cfg.modes {
                for &p in &cfg.payloads {
                    let r = &rows[i];
                    let what = format!("{t} {w} {m} {p}");
                    assert_eq!(
                        (r.transport, r.wait, r.mode, r.payload_bytes),
                        (t, w, m, p),
                        "{what}: row order"
                    );
                    assert_eq!((r.samples, r.warmup), (cfg.samples, cfg.warmup));
                    sane(&r.one_way, cfg.samples, &format!("{what} one-way"));
                    sane(&r.one_way_read, cfg.samples, &format!("{what} read"));
                    sane(&r.round_trip, cfg.samples, &format!("{what} rtt"));
                    // Each measures a longer stretch of the same exchange.
                    assert!(r.one_way.p50_ns <= r.one_way_read.p50_ns + 1_000, "{what}");
                    assert!(
                        r.one_way_read.max_ns <= r.round_trip.max_ns + 1_000,
                        "{what}"
                    );
                    assert!(r.elapsed_s > 0.0 && r.messages_per_s > 0.0, "{what}");
                    assert!(
                        r.cpu_runner_ns > 0 && r.cpu_ns_per_msg > 0.0,
                        "{what}: {r:?}"
                    );
                    let json = serde_json::to_value(r).expect("serialise");
                    assert_eq!(json["transport"], t.name());
                    assert_eq!(json["wait"], w.to_string());
                    i += 1;
                }
            }
        }
    }
    let t = table(rows);
    assert_eq!(t.lines().count(), rows.len() + 3, "{t}");
    let svg = svg_latency_vs_payload(rows);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
}

#[test]
fn iceoryx2_uds_and_futex_block_one_way() {
    in_own_domain(
        "iceoryx2_uds_and_futex_block_one_way",
        iceoryx2_uds_and_futex_block_one_way_body,
    );
}

fn iceoryx2_uds_and_futex_block_one_way_body() {
    let cfg = TransportBenchConfig {
        transports: vec![Transport::Iceoryx2, Transport::Uds, Transport::Futex],
        payloads: vec![64, 4096],
        waits: vec![Wait::Block],
        modes: vec![Mode::OneWay],
        samples: 200,
        warmup: 20,
        pin: None,
        peer_binary: Some(peer()),
    };
    let rows = run(&cfg).expect("benchmark runs");
    check_rows(&cfg, &rows);
}

#[test]
fn every_transport_and_wait_round_trip() {
    in_own_domain(
        "every_transport_and_wait_round_trip",
        every_transport_and_wait_round_trip_body,
    );
}

fn every_transport_and_wait_round_trip_body() {
    let cfg = TransportBenchConfig {
        transports: Transport::ALL.to_vec(),
        payloads: vec![64 << 10],
        waits: vec![
            Wait::Spin,
            Wait::SpinThenBlock(std::time::Duration::from_micros(20)),
        ],
        modes: vec![Mode::RoundTrip],
        samples: 50,
        warmup: 5,
        pin: None,
        peer_binary: Some(peer()),
    };
    let rows = run(&cfg).expect("benchmark runs");
    check_rows(&cfg, &rows);
}

#[test]
fn a_missing_peer_is_reported() {
    let cfg = TransportBenchConfig {
        transports: vec![Transport::Tcp],
        payloads: vec![64],
        waits: vec![Wait::Block],
        samples: 1,
        warmup: 0,
        peer_binary: Some(PathBuf::from("/nonexistent/pegsim-bench-peer")),
        ..TransportBenchConfig::default()
    };
    let err = run(&cfg).expect_err("no peer");
    assert!(err.to_string().contains("could not start"), "{err}");
}

#[test]
fn a_failing_peer_is_reported_with_its_stderr() {
    // `false` exits at once: the runner must notice while it waits for the connection.
    let cfg = TransportBenchConfig {
        transports: vec![Transport::Uds],
        payloads: vec![64],
        waits: vec![Wait::Block],
        samples: 1,
        warmup: 0,
        peer_binary: Some(PathBuf::from("/bin/false")),
        ..TransportBenchConfig::default()
    };
    let err = run(&cfg).expect_err("peer fails");
    assert!(err.to_string().contains("exited early"), "{err}");
}

#[test]
fn peer_has_help() {
    let out = std::process::Command::new(peer())
        .arg("--help")
        .output()
        .expect("run the peer");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("--transport") && text.contains("--endpoint"),
        "{text}"
    );
}
