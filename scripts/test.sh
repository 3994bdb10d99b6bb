#!/usr/bin/env bash
# All of trepan's checks, exactly as CI runs them (.ci/run calls this script):
# formatting, lints, every test of every package, the benches once each in test mode, doc tests.
# Long simulations are #[ignore]d here; run them with `cargo test --release -- --ignored`.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
# The V4L2 camera is behind a feature (bindgen needs libclang): build and lint it too.
cargo build -p trepan-hw --features v4l2 --locked
cargo clippy -p trepan-hw --features v4l2 --all-targets --locked -- -D warnings
cargo test --workspace --all-targets --locked
cargo test --workspace --doc --locked
