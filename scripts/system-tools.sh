#!/usr/bin/env bash
# Install the system tools the test suite needs, when they are missing (Debian or Ubuntu, as
# root): iproute2 (`ip`, for the network-namespace tests in tests/hosts.rs and
# transport-zenoh/tests/netns.rs) and python3-venv (scripts/python-env.sh). The tests call this
# themselves, so `cargo test --workspace` stays the one test command on a fresh machine.
#
# Idempotent (nothing happens when every tool is there) and safe to call from several tests at
# once (the install runs under an exclusive flock). Exits 1 saying what is missing when it
# cannot install (not root, no apt-get).
set -euo pipefail

missing() {
    local need=()
    command -v ip >/dev/null 2>&1 || need+=(iproute2)
    python3 -c 'import venv, ensurepip' >/dev/null 2>&1 || need+=(python3-venv)
    echo "${need[@]:-}"
}

[ -z "$(missing)" ] && exit 0
exec 9>"${TMPDIR:-/tmp}/pegsim-system-tools.lock"
flock 9
need=$(missing)  # another caller may have installed them meanwhile
[ -z "$need" ] && exit 0
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "pegsim needs these system packages for its tests: $need (install them, e.g. apt-get install $need)" >&2
    exit 1
fi
echo "installing $need for the tests" >&2
# shellcheck disable=SC2086 # a list of package names
DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $need >&2 ||
    { apt-get update >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $need >&2; }
