#!/usr/bin/env bash
# Regenerate every study table and plot of docs/results.md into an ignored folder.
#
#   scripts/reproduce-table1.sh [OUT_DIR]      (default: results/)
#
# Environment: SEED (default 1), JOBS (default: all cores), and the sizes TABLE1_RUNS (1000 games
# per sweep), MAP_CELLS (13x11), MAP_HEADINGS (4), MAP_RUNS (1), PARAMS_RUNS (100), ROOMS (20),
# ROOMS_RUNS (25), DEGRADED_RUNS (200 per row), BASELINES_RUNS (200 per pairing), ABLATION_RUNS
# (500 per reading), ADVERSARY_RUNS (1000 held-out games per pairing). With the defaults it plays
# about 29,000 games: tens of minutes on two cores.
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
STUDIES="${STUDIES:-table1 map params rooms degraded baselines ablation adversary}"
mkdir -p "$OUT"
wanted() { [[ " $STUDIES " == *" $1 "* ]]; }

run() {
    echo "+ $*" >&2
    local start=$SECONDS
    "$@" > /dev/null
    echo "  ($((SECONDS - start)) s)" >&2
}

wanted table1 && run "$PEGSIM" study table1 --runs "${TABLE1_RUNS:-1000}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted map && run "$PEGSIM" study map --cells "${MAP_CELLS:-13x11}" --headings "${MAP_HEADINGS:-4}" \
    --runs "${MAP_RUNS:-1}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted params && run "$PEGSIM" study params --which all --runs "${PARAMS_RUNS:-100}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted rooms && run "$PEGSIM" study rooms --rooms "${ROOMS:-20}" --runs "${ROOMS_RUNS:-25}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted degraded && run "$PEGSIM" study degraded --runs "${DEGRADED_RUNS:-200}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted baselines && run "$PEGSIM" study baselines --runs "${BASELINES_RUNS:-200}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted ablation && run "$PEGSIM" study ablation --runs "${ABLATION_RUNS:-500}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"
wanted adversary && run "$PEGSIM" study adversary --runs "${ADVERSARY_RUNS:-1000}" --seed "$SEED" --out "$OUT" "${JOBS_FLAG[@]}"

# Illustrations: every counterexample found, and two games of the table1 batch (seed 1) that show
# where the strategy loses: game 827 of the default sweep (the evader slips past the lanes unseen
# and escapes) and game 503 of the paper sweep (the same, passing just outside D of a pursuer).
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
if [[ "$SEED" == 1 ]]; then
    plot_game default-unseen-escape --sweep default --seed 15667910195802753779
    plot_game paper-unseen-escape --sweep paper --seed 14494543592376242072
fi

echo "tables: $(for s in $STUDIES; do printf '%s ' "$OUT/$s.md"; done)" >&2
n=$(find "$OUT/counterexamples" -name '*.toml' 2>/dev/null | wc -l)
echo "counterexamples to the sufficient condition: $n (under $OUT/counterexamples/)" >&2
