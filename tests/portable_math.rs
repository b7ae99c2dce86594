//! Same seed, same game on every machine: no game binary may take a transcendental function
//! from the C library, whose last bits differ between C libraries, versions and operating
//! systems. The game's math comes from `pegsim-math` (libm, pure Rust); this reads each game
//! binary's dynamic imports with `nm -D --undefined-only` and fails if one of them is there.
//! (The golden hashes, `services/pegsim/tests/golden.rs`, check the other half: the games
//! themselves.)

use std::process::Command;

use pegsim_e2e::bin;

/// The C library's math that would make a game machine-dependent.
const FORBIDDEN: [&str; 16] = [
    "sin", "cos", "sincos", "tan", "atan", "atan2", "asin", "acos", "exp", "log", "pow", "hypot",
    "fmod", "sinf", "cosf", "atan2f",
];

/// The processes of a game.
const GAME_BINARIES: [&str; 4] = [
    "pegsim-world",
    "pegsim-pursuer",
    "pegsim-evader",
    "pegsim-coordinator",
];

/// The undefined dynamic symbols of `path`, without their version suffix (`sin@GLIBC_2.2.5`).
fn imports(path: &std::path::Path) -> Vec<String> {
    let out = Command::new("nm")
        .args(["-D", "--undefined-only"])
        .arg(path)
        .output()
        .unwrap_or_else(|e| panic!("cannot run nm (binutils) on {}: {e}", path.display()));
    assert!(
        out.status.success(),
        "nm -D --undefined-only {} failed: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().last())
        .map(|s| s.split('@').next().unwrap_or(s).to_string())
        .collect()
}

#[test]
fn no_game_binary_imports_the_c_librarys_math() {
    for name in GAME_BINARIES {
        let path = bin(name);
        let symbols = imports(&path);
        // The reading itself must work: every one of these binaries calls the C library's
        // `write` (through std), so an empty or unparsed listing fails here, not silently.
        assert!(
            symbols.iter().any(|s| s == "write"),
            "{name}: nm listed no `write` import; cannot trust the listing: {symbols:?}"
        );
        let found: Vec<&String> = symbols
            .iter()
            .filter(|s| FORBIDDEN.contains(&s.as_str()))
            .collect();
        assert!(
            found.is_empty(),
            "{name} imports {found:?} from the C library: a call to f64::sin & co. (or `%` on \
             f64) slipped into game code; use pegsim_math"
        );
    }
}
