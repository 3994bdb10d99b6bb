#!/usr/bin/env bash
# Prints the seed that experiments/seeds.toml gives ROLE (train, select, calibrate, validate,
# test); fails when it gives none or more than one.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 1 ] || { echo "usage: $0 ROLE" >&2; exit 2; }
seeds=$(awk -v role="$1" '/^seed = /{s=$3} /^role = /{gsub(/"/, "", $3); if ($3 == role) print s}' \
  experiments/seeds.toml)
[ "$(echo "$seeds" | grep -c .)" -eq 1 ] || {
  echo "experiments/seeds.toml gives the role $1 to: ${seeds:-no seed}" >&2
  exit 1
}
echo "$seeds"
