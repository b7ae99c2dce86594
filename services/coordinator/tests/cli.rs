//! The binary refuses bad flags with a clear message and exit code 2, before touching iceoryx2.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let domain = pegsim_transport::Domain::scratch("cli");
    let out = Command::new(env!("CARGO_BIN_EXE_pegsim-coordinator"))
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
fn unknown_flag_and_bad_run_id_are_refused() {
    let (code, err) = run(&["--run-id", "x", "--frobnicate"]);
    assert_eq!(code, 2);
    assert!(err.contains("--frobnicate"), "{err}");
    let (code, err) = run(&["--run-id", "no/slashes"]);
    assert_eq!(code, 2);
    assert!(err.contains("run id"), "{err}");
    let (code, err) = run(&["--run-id", "x", "--wait", "sometimes"]);
    assert_eq!(code, 2);
    assert!(err.contains("wait strategy"), "{err}");
}
