//! Same seed, same game on every machine: no game binary may take a transcendental function
//! from the C library, whose last bits differ between C libraries, versions and operating
//! systems. The game's math comes from `pegsim-math` (libm, pure Rust); this reads each game
//! binary's dynamic imports with `nm -D --undefined-only` and fails if one of them is there
//! and called from anywhere but a crate outside the game (the Zenoh transport's runtime).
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

/// Crates linked into a game binary that are not game code: the Zenoh transport's async
/// runtime (tokio's scheduler statistics call `pow`). Their math never reaches a game.
const NOT_GAME: [&str; 2] = ["tokio::", "zenoh"];

/// The functions of `path` (demangled, without their hash) that call one of `symbols`
/// through the dynamic linker.
fn callers_of(path: &std::path::Path, symbols: &[&String]) -> Vec<String> {
    let out = Command::new("objdump")
        .args(["-d", "--no-show-raw-insn", "--demangle"])
        .arg(path)
        .output()
        .unwrap_or_else(|e| panic!("cannot run objdump (binutils) on {}: {e}", path.display()));
    assert!(out.status.success(), "objdump -d {} failed", path.display());
    let text = String::from_utf8_lossy(&out.stdout);
    let mut function = String::new();
    let mut callers = Vec::new();
    for line in text.lines() {
        if let Some(name) = line.strip_suffix(">:").and_then(|l| l.split_once(" <")) {
            function = name.1.to_string();
        } else if symbols.iter().any(|s| line.contains(&format!("<{s}@"))) {
            let bare = function
                .rsplit_once("::h")
                .map_or(function.as_str(), |(f, _)| f);
            callers.push(bare.to_string());
        }
    }
    callers.sort();
    callers.dedup();
    callers
}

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
        if found.is_empty() {
            continue;
        }
        // Imported: every function that calls it must belong to a crate outside the game.
        let callers = callers_of(&path, &found);
        assert!(
            !callers.is_empty(),
            "{name} imports {found:?} but no caller was found in its disassembly; cannot trust it"
        );
        let in_game: Vec<&String> = callers
            .iter()
            .filter(|c| !NOT_GAME.iter().any(|p| c.starts_with(p)))
            .collect();
        assert!(
            in_game.is_empty(),
            "{name} calls {found:?} from the C library in {in_game:?}: a call to f64::sin & co. \
             (or `%` on f64) slipped into game code; use pegsim_math"
        );
    }
}
