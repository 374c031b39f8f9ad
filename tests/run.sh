#!/usr/bin/env bash
# skein's test command: formatting, lints, and every test of the workspace.
# Needs only the Rust toolchain (rustup's default profile: cargo, rustfmt, clippy).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
    rustup component add rustfmt clippy
fi

# Real peers for the interop tests (PyPI packages pinned in tests/python/requirements.txt),
# in a venv under target/ made here; without python3 those tests say SKIPPED and pass.
if command -v python3 >/dev/null 2>&1; then
    if [ ! -x target/pyenv/bin/python ]; then
        python3 -m venv target/pyenv
    fi
    target/pyenv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
    export SKEIN_PYTHON="$PWD/target/pyenv/bin/python"
else
    echo "tests/run.sh: python3 not found; the Python interop tests will be skipped" >&2
fi

# tmux drives the console tests (crates/skein/tests/console.rs); they say SKIPPED without it.
if ! command -v tmux >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get install -y -qq tmux >/dev/null 2>&1 || (apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq tmux >/dev/null 2>&1) || true
fi
command -v tmux >/dev/null 2>&1 || echo "tests/run.sh: tmux not found; the console tests will be skipped" >&2

# The `zenoh` feature (agents, docs/agents.md) is built, linted and tested; the default build,
# without it, is linted too.
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked --features skein/zenoh -- -D warnings
cargo clippy -p skein --all-targets --locked -- -D warnings
cargo test --workspace --locked --features skein/zenoh
