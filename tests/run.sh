#!/usr/bin/env bash
# skein's test command: formatting, lints, and every test of the workspace.
# Needs only the Rust toolchain (rustup's default profile: cargo, rustfmt, clippy).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
    rustup component add rustfmt clippy
fi

cargo fmt --all -- --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --locked
