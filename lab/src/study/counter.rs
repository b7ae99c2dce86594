//! Counterexamples to the paper's sufficient condition (Sec. 4.1): games where the condition
//! held at detection and the evader still escaped. Each is saved as a scenario file that
//! replays the game: the scenario as played, with `[evader] start = { x, y, heading }` fixed to
//! the game's start and the sweep it played, and a first-line TOML comment giving the seed (the
//! evader's side choice and the agents' random choices come from the seed; the start no longer
//! does). Replay: `pegsim sim --scenario FILE --seed SEED`.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{FixedStart, Scenario, ScenarioError, StartSpec};
use pegsim_world::GameSummary;

use super::sweep_of;

/// Subdirectory of the output directory that holds the counterexamples.
pub const DIR: &str = "counterexamples";

/// One counterexample.
#[derive(Debug, Clone)]
pub struct Counterexample {
    /// The study that found it.
    pub study: String,
    /// The configuration within the study (e.g. `D0.75`, `cell-3-4`), file-name safe.
    pub label: String,
    /// The game.
    pub summary: GameSummary,
    /// The scenario file's text.
    pub toml: String,
}

impl Counterexample {
    /// The file's path relative to the output directory.
    pub fn path(&self) -> String {
        format!(
            "{DIR}/{}-{}-{}-seed{}.toml",
            self.study, self.label, self.summary.sweep, self.summary.seed
        )
    }
}

/// Whether a game refutes the sufficient condition: it held at detection, and the evader
/// escaped.
pub fn refutes(g: &GameSummary) -> bool {
    g.sufficient_condition == Some(true) && g.outcome == "escaped"
}

/// Keep only letters, digits, `.`, `-` and `_`.
pub fn safe_label(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The scenario file that replays game `g` of `played` (the scenario it was played in): the
/// start fixed to the game's, the sweep the game's, validated; the first line is a comment
/// with the seed.
pub fn replay_toml(
    played: &Scenario,
    g: &GameSummary,
    note: &str,
) -> Result<String, ScenarioError> {
    let mut file = played.source.clone();
    let [x, y, heading] = g.evader_start;
    file.evader.start = StartSpec::Fixed(FixedStart { x, y, heading });
    file.pursuers.sweep = sweep_of(&g.sweep);
    file.name = Some(format!(
        "{}-replay",
        played.name.replace(char::is_whitespace, "_")
    ));
    let scenario = Scenario::from_file(file)?;
    let note = note.replace(['\n', '\r'], " ");
    Ok(format!(
        "# seed = {seed}  (replay: pegsim sim --scenario THIS_FILE --seed {seed})\n\
         # {outcome} after {t:.2} s, sweep {sweep}, sufficient condition at detection: {held}; {note}\n\
         {body}",
        seed = g.seed,
        outcome = g.outcome,
        t = g.game_time_s,
        sweep = g.sweep,
        held = g
            .sufficient_condition
            .map_or("never detected", |b| if b { "held" } else { "did not hold" }),
        body = scenario.to_toml()
    ))
}

/// The seed in a replay file's first line (`# seed = N ...`).
pub fn replay_seed(text: &str) -> Option<u64> {
    let first = text.lines().next()?.trim();
    let rest = first.strip_prefix('#')?.trim().strip_prefix("seed")?.trim();
    let rest = rest.strip_prefix('=')?.trim();
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    digits.parse().ok()
}

/// The counterexamples among `games`, each played in `played` (with its sweep set or not:
/// the game's sweep is used).
pub fn collect<'a>(
    study: &str,
    label: &str,
    played: &Scenario,
    games: impl IntoIterator<Item = &'a GameSummary>,
) -> Result<Vec<Counterexample>, ScenarioError> {
    let mut out = Vec::new();
    for g in games.into_iter().filter(|g| refutes(g)) {
        let toml = replay_toml(
            played,
            g,
            &format!("found by `pegsim study {study}` ({label})"),
        )?;
        out.push(Counterexample {
            study: study.to_string(),
            label: safe_label(label),
            summary: g.clone(),
            toml,
        });
    }
    Ok(out)
}

/// The Markdown section on counterexamples: what was found, or that nothing was, and how many
/// games could have been one.
pub fn section(found: &[Counterexample], figures: &super::Figures, study: &str) -> String {
    let mut out = String::from("### Counterexamples to the sufficient condition\n\n");
    out += &format!(
        "Games where the condition held at detection: {} of {}; captured {}, escaped {}, timed out {}.\n\n",
        figures.held, figures.runs, figures.held_captured, figures.held_escaped, figures.held_timeout
    );
    if found.is_empty() {
        out += &format!(
            "**No counterexample arose in this study**: no game where the condition held ended in an escape{}.\n",
            if figures.held_timeout > 0 {
                " (games that timed out are not escapes, and are not saved)"
            } else {
                ""
            }
        );
    } else {
        out += &format!(
            "{} counterexample(s), saved as scenario files that replay the game (`pegsim sim --scenario FILE --seed SEED`):\n\n",
            found.len()
        );
        let shown = 20;
        for c in found.iter().take(shown) {
            out += &format!(
                "- [`{}`]({}) — seed {}, sweep {}, escaped at {:.2} s, start ({:.2}, {:.2}, {:.2} rad)\n",
                c.path(),
                c.path(),
                c.summary.seed,
                c.summary.sweep,
                c.summary.game_time_s,
                c.summary.evader_start[0],
                c.summary.evader_start[1],
                c.summary.evader_start[2]
            );
        }
        if found.len() > shown {
            out += &format!(
                "- … and {} more under `{DIR}/` (files `{study}-*.toml`)\n",
                found.len() - shown
            );
        }
    }
    out
}
