#!/usr/bin/env bash
# Create (or bring up to date) the project's Python virtual environment target/python-env from
# python/requirements.txt, the pegsim_agent package and the pegsim_env wheel (built here from
# python/pegsim-env with maturin), and print the path of its python.
#
# Idempotent: one stamp file holds the hash of the requirements the environment was built
# from, another the hash of the Rust and Python sources the wheel was built from (its crate and
# every workspace crate it links), and nothing is installed when they match. Safe to call from several tests at once: the work happens under an
# exclusive flock, and the stamp is written last, so a half-built environment is never taken
# for a finished one (a failed install is retried by the next call).
#
#   scripts/python-env.sh            # prints target/python-env/bin/python
#   PEGSIM_PYTHON=python3.12 scripts/python-env.sh   # build it with another interpreter
#   PEGSIM_WHEEL_PROFILE=release scripts/python-env.sh   # the wheel in cargo's release profile
#
# The wheel is built in cargo's dev profile by default: it then links the dependencies a
# `cargo test --workspace` has already built, where a profile of its own would build them all
# again (docs/bench-notes.md, "pegsim_env": what each costs, and what the game runs at in each).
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
# The pegsim_env wheel. Its stamp covers what the wheel is built from: every Rust source and
# manifest of the repository (a file the wheel does not link only costs a rebuild that cargo
# finds has nothing to do), its Python sources, Cargo.lock and the profile.
profile="${PEGSIM_WHEEL_PROFILE:-dev}"
env_pkg="$root/python/pegsim-env"
wheel_stamp="$env_dir/.pegsim-env.sha256"
wheel_want="$(
    cd "$root"
    {
        echo "$profile"
        find . \( -path ./target -o -path ./.git -o -name __pycache__ \) -prune -o -type f \( -name '*.rs' \
            -o -name Cargo.toml -o -path './python/pegsim-env/*' \) -print0 | sort -z | xargs -0 sha256sum
        sha256sum Cargo.lock
    } | sha256sum | cut -d' ' -f1
)"
fresh() { [[ -f "$1" && "$(cat "$1")" == "$2" ]]; }
if [[ -x "$env_dir/bin/python" ]] && fresh "$stamp" "$want" && fresh "$wheel_stamp" "$wheel_want"; then
    echo "$env_dir/bin/python"
    exit 0
fi

if ! fresh "$stamp" "$want" || [[ ! -x "$env_dir/bin/python" ]]; then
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
fi

if ! fresh "$wheel_stamp" "$wheel_want"; then
    rm -f "$wheel_stamp"
    wheels="$target/pegsim-env-wheels"
    rm -rf "$wheels"
    "$env_dir/bin/maturin" build --quiet --manifest-path "$env_pkg/Cargo.toml" \
        --profile "$profile" --interpreter "$env_dir/bin/python" --out "$wheels" >&2
    "$env_dir/bin/python" -m pip install --disable-pip-version-check --quiet --no-deps \
        --force-reinstall "$wheels"/pegsim_env-*.whl >&2
    echo "$wheel_want" >"$wheel_stamp"
fi
echo "$env_dir/bin/python"
