#!/usr/bin/env bash
# The full fault drills of `pegsim chaos` (the tests in tests/chaos.rs are their fast subset).
#
#   scripts/chaos.sh [OUT_DIR]      (default: results/chaos/)
#
# 1. pause, 30 games x 3 kills over all four kinds of process: every game must finish, equal the
#    fault-free game, and leave no process or shared memory behind;
# 2. stall, 30 games x 3 kills, with a backoff (300 ms) six times the deadline (50 ms), so dead
#    robots miss ticks: every game must finish and no robot may move without a command;
# 3. the world killed at 20 random moments of one game: each recording it leaves must read up to
#    its last whole frame, and the resumed game must be the fault-free one, frame for frame;
# 4. detection latency against the deadline (pursuer kills under stall, deadlines 20/100/500 ms).
# Each drill prints one line per game and a summary; OUT_DIR keeps the recordings and the logs.
set -euo pipefail

cd "$(dirname "$0")/.."
OUT="${1:-results/chaos}"
SEED="${SEED:-1}"
cargo build --release --workspace
PEGSIM=target/release/pegsim
mkdir -p "$OUT"

drill() { # NAME ARGS...
    local name=$1
    shift
    echo "+ pegsim chaos $*" >&2
    local start=$SECONDS
    "$PEGSIM" chaos --seed "$SEED" "$@" 2> "$OUT/$name.log" | tee "$OUT/$name.txt" | tail -n 2
    echo "  ($((SECONDS - start)) s; per-game lines in $OUT/$name.txt, logs in $OUT/$name.log)" >&2
}

drill pause-30 --runs 30 --kills 3 --policy pause
drill stall-30 --runs 30 --kills 3 --policy stall --deadline-ms 50 --backoff-ms 300 \
    --record-dir "$OUT/stall-recordings"
drill world-20 --runs 1 --kills 20 --targets world --policy pause \
    --record-dir "$OUT/world-recordings"
for deadline in 20 100 500; do
    drill "detection-${deadline}ms" --runs 5 --kills 2 --targets pursuer --policy stall \
        --deadline-ms "$deadline" --backoff-ms $((deadline * 4))
done
