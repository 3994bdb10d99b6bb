#!/usr/bin/env bash
# Writes tests/golden/*.json anew from the current build: run it when a change is meant to
# change what trials do, and say in the commit why the golden trials changed.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
TREPAN_BLESS_GOLDEN=1 cargo test --locked --test tests golden:: -- --test-threads 2
rm -f tests/golden/*.got.json
git status --short tests/golden
