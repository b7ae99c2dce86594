#!/usr/bin/env bash
# The benchmark page (issue 6): regenerates docs/bench.md from one run of
#   1. the transport matrix (scripts/bench-transport.sh: iceoryx2 against Unix and TCP sockets,
#      two processes, 64 B .. 1 MiB, block / spin / spin-then-block), and
#   2. the game benchmark (pegsim bench game: whole games over iceoryx2, uds, in process and
#      zenoh (loopback TCP),
#      per hop, sensor frames of 0, 64 KiB and 1 MiB, block and spin-then-block),
# with the machine's description and issue 6's goals judged from the figures.
#
# Raw results go to $OUT (default results/bench/, ignored by git); the page and copies of its
# plots go to docs/bench.md and docs/bench/. Environment: SAMPLES and WARMUP (transport
# benchmark, default 5000 / 500), SEEDS (game benchmark, default 1,2,3), OUT, COMMIT (what the
# page names as benchmarked; default git describe), DATE (when the results were taken; default
# now: give the original run's with --page-only). `--page-only` rebuilds the page from $OUT.
#
# The machine has 2 cores shared with whatever else runs: the page records the load average,
# and spinning cases suffer most from other work.
set -euo pipefail
cd "$(dirname "$0")/.."

OUT=${OUT:-results/bench}
SEEDS=${SEEDS:-1,2,3}
SAMPLES=${SAMPLES:-5000}
WARMUP=${WARMUP:-500}
export SAMPLES WARMUP OUT

COMMIT=${COMMIT:-$(git describe --always --dirty)}
DATE=${DATE:-$(date -u '+%Y-%m-%d %H:%M UTC')}

cargo build --release --quiet --workspace --bins --examples
mkdir -p "$OUT" docs/bench

# --page-only: rebuild the page from the results already in $OUT.
if [ "${1:-}" != "--page-only" ]; then
    scripts/bench-transport.sh --quiet
    target/release/pegsim bench game --seeds "$SEEDS" \
        --transport iceoryx2,iceoryx2-event,uds,inproc,zenoh --sensor-bytes 0,64K,1M --wait block,spin-then-block \
        --out "$OUT" --quiet | tee "$OUT/game.txt"
fi

cp "$OUT/transport-latency.svg" "$OUT/game-tick.svg" "$OUT"/game-tick-cdf-*.svg docs/bench/
target/release/pegsim bench page \
    --transport-json "$OUT/transport.json" --game-json "$OUT/game.json" \
    --rustc "$(rustc --version)" --commit "$COMMIT" \
    --date "$DATE" \
    --command "SAMPLES=$SAMPLES WARMUP=$WARMUP scripts/bench-transport.sh" \
    --command "pegsim bench game --seeds $SEEDS --transport iceoryx2,iceoryx2-event,uds,inproc,zenoh --sensor-bytes 0,64K,1M --wait block,spin-then-block" \
    --image "One-way latency against payload size, two processes=bench/transport-latency.svg" \
    --image "Game tick against sensor frame size=bench/game-tick.svg" \
    --image "CDF of the tick, no sensor frame=bench/game-tick-cdf-0B.svg" \
    --image "CDF of the tick, 64 KiB frames=bench/game-tick-cdf-64KiB.svg" \
    --image "CDF of the tick, 1 MiB frames=bench/game-tick-cdf-1MiB.svg" \
    --out docs/bench.md.generated
{
    cat docs/bench.md.generated
    echo "## Transport matrix (two processes)"
    echo
    echo '```'
    cat "$OUT/transport.txt"
    echo '```'
    echo
    echo "## Game benchmark: every case"
    echo
    echo '```'
    cat "$OUT/game.txt"
    echo '```'
    if [ -f docs/bench-notes.md ]; then
        echo
        cat docs/bench-notes.md
    fi
} > docs/bench.md
rm docs/bench.md.generated
echo "wrote docs/bench.md" >&2
