//! The command line's contracts: every numeric flag of `pegsim run` and `pegsim chaos` is
//! range-checked before any process starts (exit 2, naming the flag), and the exit code tells a
//! wrong input (2) from damaged data (1). `pegsim run --realtime --speed 1e-300` panicked.

use std::process::Command;

fn pegsim(args: &[&str]) -> (Option<i32>, String) {
    let domain = pegsim_transport::Domain::scratch("cli");
    let out = Command::new(env!("CARGO_BIN_EXE_pegsim"))
        .args(args)
        // A domain of its own: what it may open is no other test's business.
        .env(pegsim_transport::DOMAIN_ENV, domain.prefix())
        .output()
        .expect("pegsim runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn out_of_range_numbers_are_refused_with_exit_2_naming_the_flag() {
    let cases: &[(&[&str], &str)] = &[
        (&["run", "--realtime", "--speed", "1e-300"], "--speed"),
        (&["run", "--speed", "0"], "--speed"),
        (&["run", "--speed", "NaN"], "--speed"),
        (&["run", "--speed", "1e9"], "--speed"),
        (&["run", "--deadline-ms", "0"], "--deadline-ms"),
        (
            &["run", "--deadline-ms", "18446744073709551615"],
            "--deadline-ms",
        ),
        (
            &[
                "run",
                "--restart",
                "always",
                "--backoff-ms",
                "18446744073709551615",
            ],
            "--backoff-ms",
        ),
        (&["run", "--restart-limit", "4000000000"], "--restart-limit"),
        (&["run", "--sensor-bytes", "12"], "--sensor-bytes"),
        (&["chaos", "--deadline-ms", "0"], "--deadline-ms"),
        (&["chaos", "--backoff-ms", "99999999999"], "--backoff-ms"),
        (&["chaos", "--targets", "moon"], "moon"),
    ];
    for (args, flag) in cases {
        let (code, err) = pegsim(args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag),
            "{args:?}: the message names {flag}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn a_damaged_recording_is_a_failure_and_a_non_recording_is_a_usage_error() {
    let dir = std::env::temp_dir().join(format!("pegsim-cli-contracts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let good = dir.join("good.pgsm");
    let _ = std::fs::remove_file(&good);
    let (code, err) = pegsim(&["sim", "--record", good.to_str().expect("utf-8")]);
    assert_eq!(code, Some(0), "{err}");
    // Damage a byte in the middle (a frame, past the header): exit 1, the tick named.
    let mut bytes = std::fs::read(&good).expect("read");
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    let damaged = dir.join("damaged.pgsm");
    std::fs::write(&damaged, &bytes).expect("write");
    let (code, err) = pegsim(&["export", damaged.to_str().expect("utf-8")]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("tick"), "{err}");
    // Not a recording at all, or missing: the user's input, exit 2.
    let text = dir.join("notes.txt");
    std::fs::write(&text, "not a recording").expect("write");
    for path in [text, dir.join("missing.pgsm")] {
        let (code, err) = pegsim(&["export", path.to_str().expect("utf-8")]);
        assert_eq!(code, Some(2), "{}: {err}", path.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
