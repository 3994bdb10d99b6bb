#!/usr/bin/env bash
# All of trepan's checks, exactly as CI runs them (.ci/run calls this script):
# formatting, lints, every test of every package, the benches once each in test mode, doc tests.
# Long simulations are #[ignore]d here; run them with `cargo test --release -- --ignored`.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --all-targets --locked
cargo test --workspace --doc --locked
