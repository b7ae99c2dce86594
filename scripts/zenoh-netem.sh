#!/usr/bin/env bash
# The game over Zenoh across two network namespaces, with netem delay (issue 11's latency goal).
# Run by hand, as root: `sudo scripts/zenoh-netem.sh` (it is a benchmark, never a test).
#
# It makes two namespaces joined by a veth pair, as two hosts on one machine:
#   pzb<pid>w  10.77.9.1/24  the world and the coordinator   (iceoryx2 domain pzb<pid>w)
#   pzb<pid>a  10.77.9.2/24  the three pursuers and the evader (iceoryx2 domain pzb<pid>a)
# The private addresses exist only inside those namespaces; a trap removes the namespaces (and
# the veth pair with them) and stops every process the script started, also on failure or ^C.
#
# For each delay d in $DELAYS (ms; default "0 1 5"), `tc qdisc … netem delay d` goes on both
# ends of the veth (d each way: a tick's two network legs, observation out and command back,
# cost 2·d), and each seed in $SEEDS (default "1 2 3") is played: the processes are started
# here, each in its namespace (`ip netns exec`), with the flags `pegsim run --transport zenoh`
# gives them, but the world listening on 10.77.9.1 and the others connecting to it. The world's
# summary (JSON on stdout) gives the trajectory hash and the per-hop latencies; the hash must
# be the one of `pegsim sim` for the seed (the script fails otherwise). Printed per delay: tick
# p50 / p99 over all seeds' ticks (the median of the games' medians, the largest p99), CPU per
# tick by process (the world's stamps), the world's wake-ups per tick, and the goals judged:
# tick p50 ≤ 500 µs at 0 ms, ≤ 2·d + 500 µs under delay d.
#
# Environment: DELAYS, SEEDS, BIN (the binaries; default target/release, built if missing),
# OUT (the worlds' JSON; default results/zenoh-netem).
set -euo pipefail
cd "$(dirname "$0")/.."

DELAYS=${DELAYS:-"0 1 5"}
SEEDS=${SEEDS:-"1 2 3"}
BIN=${BIN:-target/release}
OUT=${OUT:-results/zenoh-netem}

if [ "$(id -u)" != 0 ]; then
    echo "zenoh-netem.sh: needs root (ip netns, tc)" >&2
    exit 2
fi
for tool in ip tc jq; do
    command -v "$tool" >/dev/null || { echo "zenoh-netem.sh: needs $tool" >&2; exit 2; }
done
if [ ! -x "$BIN/pegsim-world" ] || [ ! -x "$BIN/pegsim" ]; then
    cargo build --release --quiet -p pegsim -p pegsim-world -p pegsim-coordinator \
        -p pegsim-pursuer -p pegsim-evader
fi
mkdir -p "$OUT"

TAG=$$
NS_W=pzb${TAG}w
NS_A=pzb${TAG}a
VETH_W=vzb${TAG}w
VETH_A=vzb${TAG}a
ADDR_W=10.77.9.1
ADDR_A=10.77.9.2
PORT=7447
PIDS=()

cleanup() {
    local rc=$?
    for pid in "${PIDS[@]}"; do
        kill -KILL "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    done
    ip netns del "$NS_W" 2>/dev/null || true
    ip netns del "$NS_A" 2>/dev/null || true
    # Each namespace's iceoryx2 domain (named after it) leaves its global segment behind.
    rm -f /dev/shm/"$NS_W"* /dev/shm/"$NS_A"*
    exit "$rc"
}
trap cleanup EXIT INT TERM

ip netns add "$NS_W"
ip netns add "$NS_A"
ip link add "$VETH_W" netns "$NS_W" type veth peer name "$VETH_A" netns "$NS_A"
ip -n "$NS_W" addr add "$ADDR_W/24" dev "$VETH_W"
ip -n "$NS_A" addr add "$ADDR_A/24" dev "$VETH_A"
for pair in "$NS_W $VETH_W" "$NS_A $VETH_A"; do
    set -- $pair
    ip -n "$1" link set "$2" up
    ip -n "$1" link set lo up
done

# in_ns NS BINARY ARGS... &: the process in namespace NS, with that namespace's own iceoryx2
# domain (as on a host of its own); exec, so that the pid started is the process's own.
in_ns() {
    local ns=$1
    shift
    exec ip netns exec "$ns" env PEGSIM_IOX2_DOMAIN="$ns" "$@"
}

# netem is a kernel module (sch_netem); a kernel without it cannot delay: the delay cases are
# then reported as not measured, and the script ends with exit code 3.
NETEM=yes
if ! tc -n "$NS_W" qdisc replace dev "$VETH_W" root netem delay 0ms 2>/dev/null; then
    NETEM=no
    echo "this kernel has no netem qdisc (sch_netem): only the 0 ms case is measured" >&2
else
    tc -n "$NS_W" qdisc del dev "$VETH_W" root
fi

declare -A SIM_HASH
for seed in $SEEDS; do
    SIM_HASH[$seed]=$("$BIN/pegsim" sim --seed "$seed" --json | jq -r .trajectory_hash)
done

echo "uptime: $(uptime)"
printf '%-6s %-5s %8s %9s %9s %9s  %s\n' delay seeds ticks "tick p50" "tick p99" goal "cpu/tick by process, world wake/tick"
UNMEASURED=()
for d in $DELAYS; do
    worlds=()
    if [ "$NETEM" = no ]; then
        if [ "$d" != 0 ]; then
            echo "${d}ms    not measured: no netem in this kernel"
            UNMEASURED+=("$d")
            continue
        fi
    else
        for pair in "$NS_W $VETH_W" "$NS_A $VETH_A"; do
            set -- $pair
            tc -n "$1" qdisc replace dev "$2" root netem delay "${d}ms"
        done
    fi
    for seed in $SEEDS; do
        run="zb${TAG}d${d}s${seed}"
        common=(--run-id "$run" --transport zenoh --policy pause --deadline-ms 5000)
        connect=(--zenoh-connect "tcp/$ADDR_W:$PORT")
        PIDS=()
        in_ns "$NS_W" "$BIN/pegsim-world" "${common[@]}" --seed "$seed" \
            --zenoh-listen "tcp/$ADDR_W:$PORT" >"$OUT/world-d$d-s$seed.json" 2>"$OUT/world-d$d-s$seed.log" &
        world=$!
        PIDS+=("$world")
        in_ns "$NS_W" "$BIN/pegsim-coordinator" "${common[@]}" "${connect[@]}" \
            2>"$OUT/coordinator-d$d-s$seed.log" >/dev/null &
        PIDS+=($!)
        for id in 1 2 3; do
            in_ns "$NS_A" "$BIN/pegsim-pursuer" "${common[@]}" "${connect[@]}" --id "$id" \
                2>"$OUT/pursuer$id-d$d-s$seed.log" >/dev/null &
            PIDS+=($!)
        done
        in_ns "$NS_A" "$BIN/pegsim-evader" "${common[@]}" "${connect[@]}" \
            2>"$OUT/evader-d$d-s$seed.log" >/dev/null &
        PIDS+=($!)
        if ! wait "$world"; then
            echo "delay $d ms seed $seed: the world failed; see $OUT/world-d$d-s$seed.log" >&2
            exit 1
        fi
        for pid in "${PIDS[@]:1}"; do
            wait "$pid" || { echo "delay $d ms seed $seed: a process failed (logs in $OUT)" >&2; exit 1; }
        done
        PIDS=()
        worlds+=("$OUT/world-d$d-s$seed.json")
        hash=$(jq -r .trajectory_hash "$OUT/world-d$d-s$seed.json")
        if [ "$hash" != "${SIM_HASH[$seed]}" ]; then
            echo "delay $d ms seed $seed: hash $hash, pegsim sim: ${SIM_HASH[$seed]}: NOT the same game" >&2
            exit 1
        fi
    done
    # Over the seeds: ticks, the median of the tick medians, the largest p99, CPU by process
    # (mean of the games), the world's wake-ups per tick.
    jq -rs --arg d "$d" --arg seeds "$(echo $SEEDS | tr ' ' ,)" '
        def median: sort | if length % 2 == 1 then .[length/2|floor] else (.[length/2-1] + .[length/2]) / 2 end;
        (map(.latency.hops.tick.p50_ns) | median) as $p50
        | (map(.latency.hops.tick.p99_ns) | max) as $p99
        | ($d | tonumber) as $dm
        | (if $dm == 0 then 500000 else 2 * $dm * 1000000 + 500000 end) as $goal
        | (map(.latency.cpu_ns_per_tick) | (.[0] | keys) as $k
            | [$k[] as $p | "\($p) \((map(.[$p]) | add / length / 1000 * 10 | round / 10)) µs"] | join(", ")) as $cpu
        | (map(.latency.world_waits.woken / .ticks) | add / length * 100 | round / 100) as $wake
        | "\($d)ms\t\($seeds)\t\(map(.ticks) | add)\t\($p50 / 1000 * 10 | round / 10) µs\t\($p99 / 1000 * 10 | round / 10) µs\t\(if $p50 <= $goal then "met" else "NOT MET" end) (≤ \($goal / 1000) µs)\t\($cpu); world wake \($wake)"
    ' "${worlds[@]}" | tr '\t' ' '
done
echo "every game played was the one of pegsim sim (seeds $SEEDS); worlds' JSON in $OUT"
if [ "${#UNMEASURED[@]}" -gt 0 ]; then
    echo "NOT MEASURED: delays ${UNMEASURED[*]} ms (no netem qdisc in this kernel)" >&2
    exit 3
fi
