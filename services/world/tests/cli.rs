//! The world binary refuses bad input with a clear message and exit code 2, before any
//! process has to wait for it, and never overwrites a recording.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let domain = pegsim_transport::Domain::scratch("cli");
    let out = Command::new(env!("CARGO_BIN_EXE_pegsim-world"))
        .args(args)
        // A domain of its own: what it may open is no other test's business.
        .env(pegsim_transport::DOMAIN_ENV, domain.prefix())
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_scenario_sweep_speed_and_flags_are_refused() {
    let dir = std::env::temp_dir().join(format!("pegsim-world-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[environment]\nvertices = [[0,0],[0,5],[5,5],[5,0]]\ngate = [[0,0],[1,0]]\n",
    )
    .expect("write");
    let (code, err) = run(&[
        "--run-id",
        "cli1",
        "--scenario",
        bad.to_str().expect("path"),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("environment.vertices") && err.contains("clockwise"),
        "{err}"
    );

    let existing = dir.join("existing.pgsm");
    std::fs::write(&existing, b"precious").expect("write");
    let (code, err) = run(&[
        "--run-id",
        "cli2",
        "--record",
        existing.to_str().expect("path"),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("exists"), "{err}");
    assert_eq!(std::fs::read(&existing).expect("still there"), b"precious");

    let (code, err) = run(&["--run-id", "cli3", "--sweep", "spiral"]);
    assert_eq!(code, 2);
    assert!(err.contains("--sweep"), "{err}");
    let (code, err) = run(&["--run-id", "cli4", "--realtime", "--speed=-1"]);
    assert_eq!(code, 2);
    assert!(err.contains("--speed"), "{err}");
    let (code, _) = run(&["--run-id", "cli5", "--nope"]);
    assert_eq!(code, 2);
    let _ = std::fs::remove_dir_all(&dir);
}
