#!/usr/bin/env bash
# What the live Foxglove view costs the lockstep: the same process-per-robot game (paper, seed
# 3) without a viewer, with the server and no client, and with the server and a client
# subscribed to every topic. Prints the world's wall time per tick and its lockstep hop
# (tick start → every command in), median and p99, per case, with the load average.
#
#   scripts/bench-foxglove.sh [REPEATS]      # default 3; builds the release binary first
#   PEGSIM_BIN=target/debug/pegsim scripts/bench-foxglove.sh   # measure another build
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
repeats="${1:-3}"
if [[ -z "${PEGSIM_BIN:-}" ]]; then
    cargo build --release -p pegsim --manifest-path "$root/Cargo.toml" >&2
fi
pegsim="${PEGSIM_BIN:-$root/target/release/pegsim}"
python="$("$root/scripts/python-env.sh")"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# One game in mode none|server|client; prints "tick_median tick_p99 lockstep_p50 lockstep_p99"
# (µs). The client connects once the launcher says where it serves, before the game starts.
game() {
    local mode="$1" out="$work/run.json" err="$work/run.err"
    local args=(run --seed 3 --json --run-id "fxbench$$" --realtime --speed 4)
    [[ "$mode" != none ]] && args+=(--foxglove 127.0.0.1:0)
    "$pegsim" "${args[@]}" >"$out" 2>"$err" &
    local pid=$! client=""
    if [[ "$mode" == client ]]; then
        until grep -q 'serving Foxglove on' "$err"; do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.02
        done
        local url
        url="$(sed -n 's/^pegsim: serving Foxglove on //p' "$err")"
        "$python" "$root/examples/python/foxglove_client.py" "$url" --topics \
            /room,/robots,/tf,/events,/game/state,/trajectory/evader,/trajectory/p1,/trajectory/p2,/trajectory/p3 \
            --timeout-s 30 >/dev/null 2>&1 &
        client=$!
    fi
    wait "$pid"
    [[ -n "$client" ]] && { kill "$client" 2>/dev/null || true; wait "$client" 2>/dev/null || true; }
    "$python" - "$out" <<'PY'
import json, sys
run = json.load(open(sys.argv[1]))
tick = run["tick_wall_us"]
lock = run["latency"]["hops"]["lockstep"]
print(f'{tick["median"]} {tick["p99"]} {lock["p50_ns"] / 1e3:.1f} {lock["p99_ns"] / 1e3:.1f}', end=" ")
PY
    # The launcher's own account of the view: ticks sent, clients.
    sed -n 's/^pegsim: Foxglove view //p' "$err"
    echo
}

echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
printf '%-34s %s\n' case "tick median / p99 (µs)   lockstep p50 / p99 (µs)"
for case in none server client; do
    for _ in $(seq "$repeats"); do
        printf '%-34s %s\n' "$case" "$(game "$case")"
    done
done
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
