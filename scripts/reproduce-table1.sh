#!/usr/bin/env bash
# Regenerate every study table and plot of docs/results.md into an ignored folder.
#
#   scripts/reproduce-table1.sh [OUT_DIR]      (default: results/)
#
# Environment: SEED (default 1), JOBS (default: all cores), and the sizes TABLE1_RUNS (1000 games
# per sweep), MAP_CELLS (13x11), MAP_HEADINGS (4), MAP_RUNS (1), PARAMS_RUNS (100), ROOMS (20),
# ROOMS_RUNS (25), DEGRADED_RUNS (200 per row), BASELINES_RUNS (200 per pairing), ABLATION_RUNS
# (500 per reading), STALL_RUNS (10000 paper games per sweep), ADVERSARY_RUNS (1000 held-out
# games per pairing). With the defaults it plays about 49,000 games: about an hour on two cores.
#
# Besides the tables it writes OUT/GOLDEN (the golden set of tests/golden/hashes.json, i.e. which
# game the tables were made with) and OUT/MADE (commit, date, binary, load average). Before the
# studies it replays a few games of tests/golden/hashes.json with the binary and stops if one
# does not give its golden hash: a page is never made with a game other than the one pinned.
#
# STUDIES (default: all) names the studies to run, e.g. STUDIES="ablation adversary"; PEGSIM
# (default: a fresh release build) the binary to run them with — the debug build plays the same
# games. The adversaries' parameters are not searched here (that is
# `pegsim study adversary --search`, whose files are committed under services/evader/adversaries/).
set -euo pipefail

cd "$(dirname "$0")/.."
OUT="${1:-results}"
SEED="${SEED:-1}"
JOBS_FLAG=()
if [[ -n "${JOBS:-}" ]]; then JOBS_FLAG=(--jobs "$JOBS"); fi

if [[ -z "${PEGSIM:-}" ]]; then
    cargo build --release -p pegsim
    PEGSIM=target/release/pegsim
fi
STUDIES="${STUDIES:-table1 map params rooms degraded baselines ablation stall adversary}"
mkdir -p "$OUT"
wanted() { [[ " $STUDIES " == *" $1 "* ]]; }

# The binary must play the pinned game: replay golden games of the paper scenario (one per
# pairing, seeds 1 and 20) and compare their trajectory hashes.
GOLDEN_FILE=tests/golden/hashes.json
checked=0
while IFS=$'\t' read -r sweep pursuers evader seed hash; do
    got=$("$PEGSIM" sim --sweep "$sweep" --pursuers "$pursuers" --evader "$evader" --seed "$seed" --json \
        | python3 -c 'import json, sys; print(json.load(sys.stdin)["trajectory_hash"])')
    if [[ "$got" != "$hash" ]]; then
        echo "golden game (paper, $sweep, $pursuers vs $evader, seed $seed): hash '$got', expected $hash" >&2
        echo "the binary $PEGSIM does not play the game of $GOLDEN_FILE; rebuild it" >&2
        exit 1
    fi
    checked=$((checked + 1))
done < <(python3 - "$GOLDEN_FILE" <<'PY'
import json, sys
for g in json.load(open(sys.argv[1]))["games"]:
    if g["scenario"] == "paper" and g["seed"] in (1, 20):
        print("\t".join(str(g[k]) for k in ("sweep", "pursuers", "evader", "seed", "hash")))
PY
)
GOLDEN_SET=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["set"])' "$GOLDEN_FILE")
echo "$GOLDEN_SET" > "$OUT/GOLDEN"
: > "$OUT/TIMES"
{
    echo "commit: $(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . ':!docs' || echo ' (with uncommitted changes)')"
    echo "date: $(date -u '+%Y-%m-%d %H:%M UTC')"
    echo "binary: $PEGSIM (checked: $checked golden games of $GOLDEN_FILE give their hashes)"
    echo "golden set: $GOLDEN_SET"
    echo "load at start: $(uptime | sed -E 's/.*load average: //')"
} > "$OUT/MADE"
echo "golden set $GOLDEN_SET ($checked golden games replayed with $PEGSIM)" >&2

run() { # each study's command and wall time also go to OUT/TIMES
    echo "+ $*" >&2
    local start=$SECONDS
    "$@" > /dev/null
    echo "  ($((SECONDS - start)) s)" >&2
    echo "$((SECONDS - start)) s, load $(cut -d' ' -f1-3 /proc/loadavg): $*" >> "$OUT/TIMES"
}

wanted table1 && run "$PEGSIM" study table1 --runs "${TABLE1_RUNS:-1000}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted map && run "$PEGSIM" study map --cells "${MAP_CELLS:-13x11}" --headings "${MAP_HEADINGS:-4}" \
    --runs "${MAP_RUNS:-1}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted params && run "$PEGSIM" study params --which all --runs "${PARAMS_RUNS:-100}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted rooms && run "$PEGSIM" study rooms --rooms "${ROOMS:-20}" --runs "${ROOMS_RUNS:-25}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted degraded && run "$PEGSIM" study degraded --runs "${DEGRADED_RUNS:-200}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted baselines && run "$PEGSIM" study baselines --runs "${BASELINES_RUNS:-200}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted ablation && run "$PEGSIM" study ablation --runs "${ABLATION_RUNS:-500}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted stall && run "$PEGSIM" study stall --runs "${STALL_RUNS:-10000}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted adversary && run "$PEGSIM" study adversary --runs "${ADVERSARY_RUNS:-1000}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"

# Illustrations: every counterexample found, and for each sweep the first game of the table1
# batch that shows where the strategy loses: an escape in which no pursuer ever had the evader
# within D (picked from the batch's rows, so that it follows the game as it is now).
ILL="$OUT/illustrations"
mkdir -p "$ILL"
plot_game() { # NAME SIM-ARGS...
    local name=$1
    shift
    rm -f "$ILL/$name.pgsm"
    "$PEGSIM" sim "$@" --record "$ILL/$name.pgsm" > /dev/null
    "$PEGSIM" plot "$ILL/$name.pgsm" --out "$ILL/$name.svg"
}
for f in "$OUT"/counterexamples/*.toml; do
    [[ -e "$f" ]] || continue
    seed=$(head -n 1 "$f" | sed -E 's/^# seed = ([0-9]+).*/\1/')
    plot_game "$(basename "$f" .toml)" --scenario "$f" --seed "$seed"
done
ROWS="$OUT/table1-games/games.jsonl"
if [[ -f "$ROWS" ]]; then
    while read -r sweep index seed; do
        echo "unseen escape, $sweep sweep: game $index, seed $seed" >&2
        plot_game "$sweep-unseen-escape" --sweep "$sweep" --seed "$seed"
    done < <(python3 - "$ROWS" <<'PY'
import json, sys
first = {}
for line in open(sys.argv[1]):
    g = json.loads(line)
    if g["outcome"] == "escaped" and g["detection_time_s"] is None:
        first.setdefault(g["sweep"], (g["index"], g["seed"]))
for sweep, (index, seed) in sorted(first.items()):
    print(sweep, index, seed)
PY
)
fi

echo "load at end: $(uptime | sed -E 's/.*load average: //')" >> "$OUT/MADE"
echo "tables: $(for s in $STUDIES; do printf '%s ' "$OUT/$s.md"; done)" >&2
n=$(find "$OUT/counterexamples" -name '*.toml' 2>/dev/null | wc -l)
echo "counterexamples to the sufficient condition: $n (under $OUT/counterexamples/)" >&2
