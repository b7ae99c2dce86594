#!/usr/bin/env bash
# The game over Zenoh across two network namespaces, with a delay on the link between them
# (issue 11's latency goal). Run by hand, as root: `sudo scripts/zenoh-netem.sh` (it is a
# benchmark, never a test).
#
# It makes two namespaces joined by a veth pair, as two hosts on one machine:
#   pzb<pid>w  10.77.9.1/24  the world and the coordinator   (iceoryx2 domain pzb<pid>w)
#   pzb<pid>a  10.77.9.2/24  the three pursuers and the evader (iceoryx2 domain pzb<pid>a)
# The private addresses exist only inside those namespaces; a trap removes the namespaces (and
# the veth pair with them) and stops every process the script started, also on failure or ^C.
#
# The delay, d each way (a tick's two network legs, observation out and command back, cost 2·d),
# comes from one of two places ($DELAY_BY: auto, the default, takes netem where the kernel has
# it, else the relay; netem or relay forces one):
#
# - netem: `tc qdisc … netem delay d` on both ends of the veth; the processes talk directly (the
#   world listens on 10.77.9.1:7447, the others connect to it and, through Zenoh's gossip, to
#   each other).
# - relay (kernels without sch_netem, such as this machine's Firecracker guest kernel): the delay is a
#   USER-SPACE RELAY's, not the kernel's. `pegsim-delay` (bench/src/delay.rs) runs in the
#   world's namespace, one per listening process: 10.77.9.1:7447 → the world's 127.0.0.1:7447
#   and 10.77.9.1:7448 → the coordinator's 127.0.0.1:7448, each chunk released d after the
#   kernel received it (its receive stamp, as netem counts from a packet's entering the link),
#   both ways. The world and the coordinator listen on 127.0.0.1 only, and the agents on their
#   own 127.0.0.1 only, so the locators Zenoh's gossip hands across are loopback addresses the
#   other namespace cannot reach: nothing crosses but through a relay. The script checks it per
#   game: the bytes the relays forwarded must account for the agents' veth counters (`ip -s
#   link`) each way, up to the packets' headers (at most 128 bytes a packet on average); a
#   direct Zenoh link (kilobytes of observations a tick) would break that. The relay costs a
#   timer wake-up and a copy per message on top of d (measured: d = 0 is played both direct and
#   through the relay, and the difference is printed). netem delays in the kernel, where the
#   machine's other work cannot hold a packet back; the relay is a user-space process, so it
#   runs at real-time priority (`chrt $RELAY_CHRT`, default `-f 10`: SCHED_FIFO 10; it sleeps
#   but for a copy per message) lest a busy machine add its scheduling delay to every message;
#   RELAY_CHRT= (empty) runs it as an ordinary process.
#
# Each seed in $SEEDS (default "1 2 3") is played per delay in $DELAYS (ms; default "0 1 5"),
# seed by seed with the cases of a seed back to back (a drifting load weighs on all alike): the
# processes are started here, each in its namespace (`ip netns exec`), with the flags `pegsim
# run --transport zenoh` gives them. The world's summary (JSON on stdout) gives the trajectory
# hash and the per-hop latencies; the hash must be the one of `pegsim sim` for the seed (the
# script fails otherwise). Printed per case at the end: the load average (least–most before its
# games), tick p50 / p99 over all seeds' ticks (the median of the games' medians, the largest
# p99), CPU per tick by process (the world's stamps), the world's wake-ups per tick, and the
# goals judged: tick p50 ≤ 500 µs at 0 ms (direct or relay), ≤ 2·d + 500 µs under delay d; in
# relay cases also the bytes the relays forwarded against the veth's counters and how late the
# relays wrote the chunks beyond d (their own timing, `late_us_*` in their JSON).
#
# Environment: DELAYS, SEEDS, DELAY_BY, RELAY_CHRT, BIN (the binaries; default target/release,
# built if missing), OUT (the worlds', relays' JSON and every log; default results/zenoh-netem),
# ZENOH_CONFIG_FILE (a Zenoh json5 file every process reads with --zenoh-config, e.g. to try
# Zenoh's options; default none).
set -euo pipefail
cd "$(dirname "$0")/.."

DELAYS=${DELAYS:-"0 1 5"}
SEEDS=${SEEDS:-"1 2 3"}
DELAY_BY=${DELAY_BY:-auto}
BIN=${BIN:-target/release}
OUT=${OUT:-results/zenoh-netem}
RELAY_CHRT=${RELAY_CHRT-"-f 10"}
ZENOH_CONFIG_FILE=${ZENOH_CONFIG_FILE:-}
if [ -n "$ZENOH_CONFIG_FILE" ] && [ ! -r "$ZENOH_CONFIG_FILE" ]; then
    echo "zenoh-netem.sh: ZENOH_CONFIG_FILE=$ZENOH_CONFIG_FILE: no such readable file" >&2
    exit 2
fi

if [ "$(id -u)" != 0 ]; then
    echo "zenoh-netem.sh: needs root (ip netns, tc)" >&2
    exit 2
fi
case "$DELAY_BY" in
    auto | netem | relay) ;;
    *) echo "zenoh-netem.sh: DELAY_BY=$DELAY_BY: not auto, netem or relay" >&2; exit 2 ;;
esac
for tool in ip tc jq; do
    command -v "$tool" >/dev/null || { echo "zenoh-netem.sh: needs $tool" >&2; exit 2; }
done
if [ ! -x "$BIN/pegsim-world" ] || [ ! -x "$BIN/pegsim" ] || [ ! -x "$BIN/pegsim-delay" ]; then
    cargo build --release --quiet -p pegsim -p pegsim-world -p pegsim-coordinator \
        -p pegsim-pursuer -p pegsim-evader -p pegsim-bench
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
COORD_PORT=7448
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

# netem is a kernel module (sch_netem); without it the delays go through the relay.
NETEM=yes
if ! tc -n "$NS_W" qdisc replace dev "$VETH_W" root netem delay 0ms 2>/dev/null; then
    NETEM=no
else
    tc -n "$NS_W" qdisc del dev "$VETH_W" root
fi
if [ "$DELAY_BY" = netem ] && [ "$NETEM" = no ]; then
    echo "zenoh-netem.sh: DELAY_BY=netem, but this kernel has no netem qdisc (sch_netem)" >&2
    exit 2
fi
if [ "$DELAY_BY" = auto ]; then
    DELAY_BY=$([ "$NETEM" = yes ] && echo netem || echo relay)
fi
if [ "$DELAY_BY" = relay ]; then
    echo "delays by a user-space TCP relay (pegsim-delay, d each way plus its own cost; $([ -n "$RELAY_CHRT" ] && echo "chrt $RELAY_CHRT" || echo "ordinary priority")), not by netem$([ "$NETEM" = no ] && echo ': this kernel has no netem qdisc')"
fi

# The cases: "d mode". Under the relay, d = 0 is played both direct and through the relay (the
# relay's own cost is the difference).
CASES=()
for d in $DELAYS; do
    if [ "$DELAY_BY" = netem ]; then
        CASES+=("$d netem")
    else
        [ "$d" = 0 ] && CASES+=("0 direct")
        CASES+=("$d relay")
    fi
done

declare -A SIM_HASH
for seed in $SEEDS; do
    SIM_HASH[$seed]=$("$BIN/pegsim" sim --seed "$seed" --json | jq -r .trajectory_hash)
done

# veth_stats: "tx_bytes tx_packets rx_bytes rx_packets" so far of the agents' end of the veth.
veth_stats() {
    ip -n "$NS_A" -s -j link show dev "$VETH_A" |
        jq -r '.[0].stats64 | "\(.tx.bytes) \(.tx.packets) \(.rx.bytes) \(.rx.packets)"'
}

# start_relay NAME LISTEN TO D: a pegsim-delay in the world's namespace, waited for until it
# listens (10 s at most; Zenoh's connect retries would cover a later start, but a relay that
# cannot start must stop the script with its reason).
start_relay() {
    local name=$1 log=$OUT/$1.log
    : >"$log"
    # shellcheck disable=SC2086 # RELAY_CHRT is chrt's flags, split on purpose
    in_ns "$NS_W" ${RELAY_CHRT:+chrt $RELAY_CHRT} "$BIN/pegsim-delay" --listen "$2" --to "$3" \
        --delay-ms "$4" >"$OUT/$name.json" 2>"$log" &
    local pid=$!
    PIDS+=("$pid")
    RELAYS+=("$pid")
    local deadline=$((SECONDS + 10))
    until grep -q "listening on" "$log"; do
        if ! kill -0 "$pid" 2>/dev/null || [ "$SECONDS" -ge "$deadline" ]; then
            echo "relay $name did not start: $(cat "$log")" >&2
            exit 1
        fi
        sleep 0.05
    done
}

# HEADER_MAX: the most bytes a packet may add on average to what the relays forwarded (Ethernet
# 14 + IPv4 20 + TCP with timestamps 32 = 66 for a segment; pure ACKs, ARP and IPv6 neighbour
# discovery carry no relayed byte at all and are that size or less). A Zenoh link that bypassed
# the relays would carry observations (2000 B) and team states (2488 B) a tick on its own.
HEADER_MAX=128

# play SEED CASE: one game of the seed in the case ("d mode"), its hash checked; in relay cases
# the relays' byte counts checked against the veth's. Adds the world's JSON, the load average
# before the game and, for the relay, its JSON and byte sums to the case's lists.
declare -A WORLDS LOADS RELAY_JSON RELAYED
play() {
    local seed=$1 c=$2
    local d=${c% *} mode=${c#* }
    local tag="$mode-d$d-s$seed" run="zb${TAG}${mode}d${d}s${seed}"
    local common=(--run-id "$run" --transport zenoh --policy pause --deadline-ms 5000)
    if [ -n "$ZENOH_CONFIG_FILE" ]; then
        common+=(--zenoh-config "$ZENOH_CONFIG_FILE")
    fi
    local world_listen coord_net agent_net before after world game pid
    LOADS[$c]+=" $(cut -d' ' -f1 /proc/loadavg)"
    if [ "$mode" = netem ]; then
        for pair in "$NS_W $VETH_W" "$NS_A $VETH_A"; do
            set -- $pair
            tc -n "$1" qdisc replace dev "$2" root netem delay "${d}ms"
        done
    fi
    PIDS=()
    RELAYS=()
    if [ "$mode" = relay ]; then
        start_relay "relay-world-$tag" "$ADDR_W:$PORT" "127.0.0.1:$PORT" "$d"
        start_relay "relay-coordinator-$tag" "$ADDR_W:$COORD_PORT" "127.0.0.1:$COORD_PORT" "$d"
        world_listen=(--zenoh-listen "tcp/127.0.0.1:$PORT")
        coord_net=(--zenoh-connect "tcp/127.0.0.1:$PORT" --zenoh-listen "tcp/127.0.0.1:$COORD_PORT")
        agent_net=(--zenoh-connect "tcp/$ADDR_W:$PORT" --zenoh-connect "tcp/$ADDR_W:$COORD_PORT"
            --zenoh-listen "tcp/127.0.0.1:0")
    else
        world_listen=(--zenoh-listen "tcp/$ADDR_W:$PORT")
        coord_net=(--zenoh-connect "tcp/$ADDR_W:$PORT")
        agent_net=(--zenoh-connect "tcp/$ADDR_W:$PORT")
    fi
    before=($(veth_stats))
    in_ns "$NS_W" "$BIN/pegsim-world" "${common[@]}" --seed "$seed" "${world_listen[@]}" \
        >"$OUT/world-$tag.json" 2>"$OUT/world-$tag.log" &
    world=$!
    PIDS+=("$world")
    game=("$world")
    in_ns "$NS_W" "$BIN/pegsim-coordinator" "${common[@]}" "${coord_net[@]}" \
        2>"$OUT/coordinator-$tag.log" >/dev/null &
    PIDS+=($!)
    game+=($!)
    for id in 1 2 3; do
        in_ns "$NS_A" "$BIN/pegsim-pursuer" "${common[@]}" "${agent_net[@]}" --id "$id" \
            2>"$OUT/pursuer$id-$tag.log" >/dev/null &
        PIDS+=($!)
        game+=($!)
    done
    in_ns "$NS_A" "$BIN/pegsim-evader" "${common[@]}" "${agent_net[@]}" \
        2>"$OUT/evader-$tag.log" >/dev/null &
    PIDS+=($!)
    game+=($!)
    if ! wait "$world"; then
        echo "$d ms $mode seed $seed: the world failed; see $OUT/world-$tag.log" >&2
        exit 1
    fi
    for pid in "${game[@]:1}"; do
        wait "$pid" || { echo "$d ms $mode seed $seed: a process failed (logs in $OUT)" >&2; exit 1; }
    done
    for pid in "${RELAYS[@]}"; do
        kill -TERM "$pid"
        wait "$pid" || { echo "$d ms $mode seed $seed: a relay failed (logs in $OUT)" >&2; exit 1; }
    done
    after=($(veth_stats))
    PIDS=()
    WORLDS[$c]+=" $OUT/world-$tag.json"
    hash=$(jq -r .trajectory_hash "$OUT/world-$tag.json")
    if [ "$hash" != "${SIM_HASH[$seed]}" ]; then
        echo "$d ms $mode seed $seed: hash $hash, pegsim sim: ${SIM_HASH[$seed]}: NOT the same game" >&2
        exit 1
    fi
    if [ "$mode" = relay ]; then
        # What the relays forwarded must account for what crossed the veth, each way.
        local up down tx txp rx rxp bytes packets relay i
        read -r up down < <(jq -rs '"\(map(.bytes_to_target) | add) \(map(.bytes_to_client) | add)"' \
            "$OUT/relay-world-$tag.json" "$OUT/relay-coordinator-$tag.json")
        tx=$((after[0] - before[0])) txp=$((after[1] - before[1]))
        rx=$((after[2] - before[2])) rxp=$((after[3] - before[3]))
        for way in "agents → world $tx $txp $up" "world → agents $rx $rxp $down"; do
            set -- $way
            bytes=$4 packets=$5 relay=$6
            if [ "$relay" -gt "$bytes" ] || [ $((bytes - relay)) -gt $((packets * HEADER_MAX)) ]; then
                echo "$d ms relay seed $seed: $1 $2 $3: the veth carried $bytes bytes in $packets packets, the relays forwarded $relay: traffic BYPASSED the relay" >&2
                exit 1
            fi
        done
        RELAY_JSON[$c]+=" $OUT/relay-world-$tag.json $OUT/relay-coordinator-$tag.json"
        # to the world's side, back, veth tx, tx packets, rx, rx packets
        local sums=($up $down $tx $txp $rx $rxp) had=(${RELAYED[$c]:-0 0 0 0 0 0})
        for i in 0 1 2 3 4 5; do
            sums[i]=$((sums[i] + had[i]))
        done
        RELAYED[$c]="${sums[*]}"
    fi
}

# Seed by seed, every case back to back: a load that drifts (a shared machine) then weighs on
# all cases alike, rather than on whichever case happened to run during a build.
echo "uptime: $(uptime)"
for seed in $SEEDS; do
    for c in "${CASES[@]}"; do
        play "$seed" "$c"
    done
done

printf '%-12s %-11s %-5s %6s %9s %9s %-20s  %s\n' case load seeds ticks "tick p50" "tick p99" goal "cpu/tick by process, world wake/tick"
declare -A P50
for c in "${CASES[@]}"; do
    d=${c% *}
    mode=${c#* }
    # Over the seeds: ticks, the median of the tick medians, the largest p99, CPU by process
    # (mean of the games), the world's wake-ups per tick; the load: least–most before a game.
    load=$(tr ' ' '\n' <<<"${LOADS[$c]}" | sed '/^$/d' | sort -n | sed -n '1p;$p' | paste -sd-)
    line=$(jq -rs --arg case "${d}ms $mode" --arg load "$load" --arg seeds "$(echo $SEEDS | tr ' ' ,)" '
        def median: sort | if length % 2 == 1 then .[length/2|floor] else (.[length/2-1] + .[length/2]) / 2 end;
        (map(.latency.hops.tick.p50_ns) | median) as $p50
        | (map(.latency.hops.tick.p99_ns) | max) as $p99
        | ($case | split("ms")[0] | tonumber) as $dm
        | (2 * $dm * 1000000 + 500000) as $goal
        | (map(.latency.cpu_ns_per_tick) | (.[0] | keys) as $k
            | [$k[] as $p | "\($p) \((map(.[$p]) | add / length / 1000 * 10 | round / 10)) µs"] | join(", ")) as $cpu
        | (map(.latency.world_waits.woken / .ticks) | add / length * 100 | round / 100) as $wake
        | "\($case)\t\($load)\t\($seeds)\t\(map(.ticks) | add)\t\($p50 / 1000 * 10 | round / 10) µs\t\($p99 / 1000 * 10 | round / 10) µs\t\(if $p50 <= $goal then "met" else "NOT MET" end) (≤ \($goal / 1000) µs)\t\($cpu); world wake \($wake)\t\($p50 | floor)"
    ' ${WORLDS[$c]})
    IFS=$'\t' read -r -a col <<<"$line"
    printf '%-12s %-11s %-5s %6s %9s %9s %-20s  %s\n' "${col[@]:0:8}"
    P50[$c]=${col[8]}
    if [ "$mode" = relay ]; then
        relayed=(${RELAYED[$c]})
        # Bytes on the veth beyond the relayed ones, per packet (tenths), each way.
        hdr_tx=$(((relayed[2] - relayed[0]) * 10 / relayed[3]))
        hdr_rx=$(((relayed[4] - relayed[1]) * 10 / relayed[5]))
        echo "             relayed ${relayed[0]} B agents → world, ${relayed[1]} B back; the agents' veth: tx ${relayed[2]} B in ${relayed[3]} packets, rx ${relayed[4]} B in ${relayed[5]} packets: $((hdr_tx / 10)).$((hdr_tx % 10)) / $((hdr_rx / 10)).$((hdr_rx % 10)) B a packet more than relayed (headers: nothing bypassed the relays)"
        jq -rs '"             the relays wrote each chunk late beyond d by p50 \(map(.late_us_p50) | sort | .[length/2|floor] | . * 10 | round / 10) µs (median of the \(length) relays), p99 \(map(.late_us_p99) | max | round) µs, max \(map(.late_us_max) | max | round) µs (largest); \(map(.chunks) | add) chunks"' ${RELAY_JSON[$c]}
    fi
done
if [ -n "${P50["0 direct"]:-}" ] && [ -n "${P50["0 relay"]:-}" ]; then
    echo "the relay's own cost at 0 ms (two relay passes a tick): tick p50 through the relay minus direct: $(( (P50["0 relay"] - P50["0 direct"]) / 1000 )) µs"
fi
echo "every game played was the one of pegsim sim (seeds $SEEDS); worlds' and relays' JSON in $OUT"
if [ "$DELAY_BY" = relay ]; then
    echo "the delays are a user-space relay's (pegsim-delay), not netem's"
fi
