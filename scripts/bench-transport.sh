#!/usr/bin/env bash
# Transport benchmark (issue 6): iceoryx2 zero-copy pub-sub against Unix and TCP sockets, two
# processes, payloads 64 B .. 1 MiB, wait strategies block / spin / spin-then-block.
#
# Builds in release, runs the full matrix and writes into results/bench/ (ignored by git):
#   transport.json          machine, configuration and every figure of every case
#   transport-latency.svg   p50 and p99 against payload size, log-log, one line per transport/wait
#   transport.txt           the table printed on stdout
#
# Environment: SAMPLES (default 5000), WARMUP (500), MODES (one-way), OUT (results/bench).
# Extra arguments go to the benchmark, e.g. `--pin 0,1`, `--modes one-way,round-trip`,
# `--transports iceoryx2,uds`; `--help` lists them (they are the options of
# `pegsim bench transport`).
#
# Spinning needs a core per process: on a 2-core machine, anything else running (a build)
# shows up as millisecond outliers. The JSON records the load average.
set -euo pipefail
cd "$(dirname "$0")/.."

SAMPLES=${SAMPLES:-5000}
WARMUP=${WARMUP:-500}
MODES=${MODES:-one-way}
OUT=${OUT:-results/bench}

cargo build --release --quiet -p pegsim-bench --bins --examples
mkdir -p "$OUT"
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
start=$(date +%s)
target/release/examples/bench-transport \
    --transports iceoryx2,uds,tcp,futex \
    --payloads 64,4K,64K,1M \
    --waits block,spin,spin-then-block \
    --modes "$MODES" \
    --samples "$SAMPLES" --warmup "$WARMUP" \
    --out "$OUT" "$@" | tee "$OUT/transport.txt"
echo "took $(( $(date +%s) - start )) s; load average after: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
