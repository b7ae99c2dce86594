//! The binary refuses bad flags with a clear message and exit code 2, before touching iceoryx2.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pegsim-pursuer"))
        .args(args)
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_flags_are_refused() {
    let (code, err) = run(&["--id", "4", "--run-id", "x"]);
    assert_eq!(code, 2);
    assert!(err.contains("--id"), "{err}");
    let (code, err) = run(&["--id", "1", "--run-id", "x", "--corrupt", "gently"]);
    assert_eq!(code, 2);
    assert!(err.contains("gently"), "{err}");
    let (code, err) = run(&["--id", "1", "--run-id", ""]);
    assert_eq!(code, 2);
    assert!(err.contains("run id"), "{err}");
}
