#!/usr/bin/env bash
# Regenerate tests/golden/hashes.json: the trajectory hashes every platform must reproduce.
# Run it when a change alters the game on purpose, then review `git diff tests/golden/`: each
# line is one game (scenario, sweep, strategies, seed, outcome, ticks, hash). The new `set`
# digest goes into docs/results.md's "made with" line when the page is regenerated.
set -euo pipefail
cd "$(dirname "$0")/.."
PEGSIM_WRITE_GOLDEN=1 cargo test -p pegsim --test golden golden_hashes_replay -- --exact
git --no-pager diff --stat -- tests/golden/hashes.json || true
echo "golden set: $(grep -o '"set": "[0-9a-f]*"' tests/golden/hashes.json)"
