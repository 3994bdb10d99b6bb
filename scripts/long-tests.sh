#!/usr/bin/env bash
# The long simulations kept out of the default test run (#[ignore]d): whole network trials,
# minutes each. Release build; a graphics adapter is required (Mesa's software renderer is
# installed by scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
export TREPAN_REQUIRE_ADAPTER="${TREPAN_REQUIRE_ADAPTER:-1}"
cargo test --release --locked --test tests -- --ignored --test-threads 1 --skip real_loop:: "$@"
# The real loop against the fake controller and the fake force sensor for 30 min of loop time
# with random faults on both links (tests/real_loop.rs; TREPAN_SOAK_S shortens it).
cargo test --release --locked --test tests real_loop:: -- --ignored --nocapture
