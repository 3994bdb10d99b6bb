#!/usr/bin/env bash
# The rows of README's headline table: the paper, journal and trepan methods x the oracle and
# the network x paper eggs, hard eggs and mouse skulls, 100 trials a row, fixed here before any
# runs, into results/ROLE/SCENARIO-PERCEPTION (each a whole `trepan batch`; a row already
# finished is read again, an interrupted one goes on).
#
#   scripts/release-table.sh validate   the validate seed's rows (any time)
#   scripts/release-table.sh test       the test seed's rows: once per frozen release of the
#                                       models and methods, from a clean checkout
#
# Every row of one run is made at one commit: a row found finished at another commit stops the
# script (remove it to run it again). Then `trepan table --update README.md` writes the tables
# (results/tables.toml).
# TREPAN names the binary (default: the release build, built if missing); JOBS the trials run
# at once (default: one per CPU).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 1 ] && { [ "$1" = validate ] || [ "$1" = test ]; } ||
  { echo "usage: $0 validate|test" >&2; exit 2; }
role=$1
if [ "$role" = test ] && [ -n "$(git status --porcelain --untracked-files=no)" ]; then
  echo "the test seed is read from a committed release only: the checkout has changes" >&2
  exit 1
fi
seed=$(scripts/seed-of.sh "$role")
trepan=${TREPAN:-target/release/trepan}
[ -x "$trepan" ] || cargo build --release --locked
jobs=()
[ -n "${JOBS:-}" ] && jobs=(--jobs "$JOBS")
head=$(git rev-parse HEAD)
for scenario in paper-egg paper-egg-journal paper-egg-trepan hard-egg hard-egg-journal \
  hard-egg-trepan mouse-skull-paper mouse-skull-journal mouse-skull; do
  for perception in oracle network; do
    out="results/$role/$scenario-$perception"
    # One table, one commit: a row finished at another commit is not kept by mistake.
    if [ -f "$out/summary.json" ]; then
      made=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["git_commit"])' \
        "$out/summary.json")
      if [ "$made" != "$head" ]; then
        echo "$out was made at $made, not at $head: remove it to run the row again" >&2
        exit 1
      fi
    fi
    "$trepan" batch "scenarios/$scenario.toml" --perception "$perception" --seed "$seed" \
      --trials 100 "${jobs[@]}" --out "$out" --resume
  done
done
