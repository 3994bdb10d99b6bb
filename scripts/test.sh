#!/usr/bin/env bash
# All of trepan's checks, exactly as CI runs them (.ci/run calls this script):
# formatting, lints, every test of every package, the benches once each in test mode, doc tests.
# Long simulations are #[ignore]d here; scripts/long-tests.sh runs them.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
# setup.sh has just installed Mesa's software renderer: a test that finds no graphics adapter
# fails rather than skips (TREPAN_REQUIRE_ADAPTER=0 lets it skip).
export TREPAN_REQUIRE_ADAPTER="${TREPAN_REQUIRE_ADAPTER:-1}"
# A one-node Slurm cluster for the cluster test (tests/slurm.rs), which then fails rather than
# skips where it is missing (TREPAN_REQUIRE_SLURM=0 and no slurm-up lets it skip).
if [ "${TREPAN_REQUIRE_SLURM:-1}" = 1 ]; then
  scripts/slurm-up.sh
fi
export TREPAN_REQUIRE_SLURM="${TREPAN_REQUIRE_SLURM:-1}"
cargo fmt --all --check
# No crate's modules may import each other in a circle: each crate reads as layers.
scripts/module-cycles.py
cargo clippy --workspace --all-targets --locked -- -D warnings
# The V4L2 camera is behind a feature (bindgen needs libclang): lint it, and build the tests
# with it. Naming it across the workspace keeps one feature resolution (no second build).
cargo clippy --workspace --all-targets --locked --features trepan-hw/v4l2,rerun -- -D warnings
# The GPU path (burn's wgpu backend for training and inference) is a feature too: lint it.
cargo clippy --workspace --all-targets --locked --features gpu -- -D warnings
# The tests that measure time (the real loop's periods, the Net F/T stream, the armed run) sit
# in modules named `timing`: they run in a step of their own, one at a time, so that the batch
# tests do not share their two cores. The benches run once each in test mode in a step of
# their own too (criterion's harness takes no `--skip`).
cargo test --workspace --tests --locked --features trepan-hw/v4l2 -- --skip timing::
cargo test --workspace --bench '*' --locked --features trepan-hw/v4l2
cargo test --workspace --tests --locked --features trepan-hw/v4l2 timing:: -- --test-threads 1
# Recording for rerun is the `rerun` feature, off by default (the steps above test its refusal):
# the recordings' own tests with it on.
cargo test --locked --features trepan-hw/v4l2,rerun --test tests record::
cargo test --workspace --doc --locked
