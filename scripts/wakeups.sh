#!/usr/bin/env bash
# Lost wake-ups (issue 10): play RUNS consecutive `pegsim run` games (release build, iceoryx2,
# seeds cycling through SEEDS) and count, from each world's summary, the ticks that advanced
# because some process polled instead of being woken (`advanced_by_poll`). Prints one line per
# game that had any, then the totals; exits 1 if any tick advanced by the poll. A wait moves on
# without a wake-up only by the look it takes after 100 ms without any notification (`RESCUE`);
# `lost` counts the ones whose look found a notification in the listener that had not woken the
# process (a lost wake-up proper). `notifies_slower_than_the_poll` counts the `notify` calls of
# every process (the coordinator's as it reports them at its end) that took longer than the
# 2 ms poll: the sender was preempted between its receiver's event bit and its socket write.
# Since 2026-12-23 a poll leaves the listener alone, so such a notification only comes late.
#
# Environment: RUNS (default 1000), SEEDS (default 10: seeds 1..SEEDS), WAIT (default block),
# WAKE (default bell: pegsim's doorbell; event: iceoryx2's events),
# PEGSIM (default target/release/pegsim; built if it is the default and missing).
set -euo pipefail
cd "$(dirname "$0")/.."

RUNS=${RUNS:-1000}
SEEDS=${SEEDS:-10}
WAIT=${WAIT:-block}
WAKE=${WAKE:-bell}
PEGSIM=${PEGSIM:-target/release/pegsim}
if [ "$PEGSIM" = target/release/pegsim ]; then
    cargo build --release --quiet --workspace --bins
fi

games=0 polled_games=0 polled_ticks=0 lost_waits=0 ticks=0 slow=0 slow_notifies_total=0
for i in $(seq 0 $((RUNS - 1))); do
    seed=$((i % SEEDS + 1))
    summary=$("$PEGSIM" run --json --seed "$seed" --wait "$WAIT" --wake "$WAKE" --run-id "wakeups$$-$i")
    # The summary is large (latency histograms): it goes to python on stdin, not in argv.
    read -r adv n median lost slow_notifies by < <(printf '%s' "$summary" | python3 -c '
import json, sys
s = json.load(sys.stdin)
w = s
lat = w.get("latency", {})
lost = sum(lat.get("lost_wakeups_by", {}).values())
print(w.get("advanced_by_poll", -1), w.get("tick_wall_us", {}).get("n", 0),
      w.get("tick_wall_us", {}).get("median", 0), lost, sum(lat.get("slow_notifies_by", {}).values()),
      json.dumps(lat.get("advanced_by_poll_by", {}), separators=(",", ":")) + " lost " +
      json.dumps(lat.get("lost_wakeups_by", {}), separators=(",", ":")) + " slow notifies " +
      json.dumps(lat.get("slow_notifies_by", {}), separators=(",", ":")))
')
    if [ "$adv" -lt 0 ]; then
        echo "game $i (seed $seed): the summary has no advanced_by_poll" >&2
        exit 2
    fi
    games=$((games + 1))
    ticks=$((ticks + n))
    if [ "$median" -gt 1000 ]; then slow=$((slow + 1)); fi
    slow_notifies_total=$((slow_notifies_total + slow_notifies))
    if [ "$adv" -gt 0 ]; then
        polled_games=$((polled_games + 1))
        polled_ticks=$((polled_ticks + adv))
        lost_waits=$((lost_waits + lost))
        echo "game $i (seed $seed): $adv of $n ticks advanced by the poll $by; median tick ${median} us; notifications slower than the poll: $slow_notifies"
    fi
done
echo "games=$games ticks=$ticks games_with_polled_ticks=$polled_games ticks_advanced_by_poll=$polled_ticks waits_that_found_a_lost_wakeup=$lost_waits games_with_median_tick_over_1ms=$slow notifies_slower_than_the_poll=$slow_notifies_total wait=$WAIT wake=$WAKE load=\"$(cut -d' ' -f1-3 /proc/loadavg)\""
[ "$polled_ticks" -eq 0 ]
