#!/usr/bin/env bash
# Create (or bring up to date) the project's Python virtual environment target/python-env from
# python/requirements.txt and the pegsim_agent package, and print the path of its python.
#
# Idempotent: a stamp file holds the hash of the requirements it was built from, and nothing is
# installed when it matches. Safe to call from several tests at once: the work happens under an
# exclusive flock, and the stamp is written last, so a half-built environment is never taken
# for a finished one (a failed install is retried by the next call).
#
#   scripts/python-env.sh            # prints target/python-env/bin/python
#   PEGSIM_PYTHON=python3.12 scripts/python-env.sh   # build it with another interpreter
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
env_dir="$target/python-env"
requirements="$root/python/requirements.txt"
stamp="$env_dir/.requirements.sha256"
python="${PEGSIM_PYTHON:-python3}"

mkdir -p "$target"
exec 9>"$target/python-env.lock"
flock 9

# The pegsim_agent package (python/pegsim-agent) is installed from the repository too, so its
# sources are part of what the stamp covers.
agent_pkg="$root/python/pegsim-agent"
want="$(cat "$requirements" "$agent_pkg/pyproject.toml" | sha256sum | cut -d' ' -f1)"
if [[ -x "$env_dir/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
    echo "$env_dir/bin/python"
    exit 0
fi

rm -f "$stamp"
if [[ ! -x "$env_dir/bin/python" ]]; then
    "$root/scripts/system-tools.sh" >&2 # python3-venv, where the system lacks it
    "$python" -m venv "$env_dir" >&2
fi
"$env_dir/bin/python" -m pip install --disable-pip-version-check --quiet \
    --requirement "$requirements" >&2
# Editable: the tests and examples always run the package as it is in the working tree.
"$env_dir/bin/python" -m pip install --disable-pip-version-check --quiet --no-deps \
    --editable "$agent_pkg" >&2
echo "$want" >"$stamp"
echo "$env_dir/bin/python"
