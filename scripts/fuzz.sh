#!/usr/bin/env bash
# Fuzz the scenario reader, the recording reader and the codec with CASES inputs each
# (default 10^6), release build, and print the inputs tried and panics found per parser.
# The suite (`cargo test`) runs the same targets with 20 000 inputs each.
#   CASES=1000000 scripts/fuzz.sh
set -euo pipefail
cd "$(dirname "$0")/.."
CASES="${CASES:-1000000}"
echo "fuzzing with $CASES inputs per parser ($(uptime | sed 's/.*load/load/'))"
start=$(date +%s)
set +e
out=$(PEGSIM_FUZZ_CASES="$CASES" cargo test --release -p pegsim-world --test fuzz -- --nocapture --test-threads 1 2>&1)
rc=$?
set -e
# libtest prints "test NAME ... " and the test's own line may follow on the same line.
echo "$out" | grep -oE 'fuzz [a-z]+: .*' || true
failed=$(echo "$out" | grep -cE 'fuzz [a-z]+: a panic within' || true)
echo "parsers with a panic: $failed; $(( $(date +%s) - start )) s"
if [ "$rc" -ne 0 ]; then
  echo "$out" | grep -E 'panicked|minimal failing input' | head -20
  exit 1
fi
