#!/usr/bin/env bash
# Trains a completion network from random weights on seeds of their roles
# (experiments/seeds.toml): frames of the train seed, every epoch scored on frames of the select
# seed, the best epoch kept as OUT/best, its calibration fitted on the calibrate seed. Nothing of
# the test seed is read.
#
#   scripts/retrain-network.sh SCENARIO OUT EPOCHS [trepan train options...]
#
# OUT/best is the epoch with the lowest completion MAPE on the select frames (its data.json
# records the train, select and calibrate trials). Its calibration: `trepan calibrate` on trials
# 0-3 of the calibrate seed under SCENARIO, then the calibrated readings' spread on trials 4-7
# under SPREAD_SCENARIO (the method that reads it; default SCENARIO).
# Run it again with the same arguments (or more epochs) and it goes on after the last finished
# epoch. The learning rate is 0.001 for the first half of the epochs, 0.0003 to three quarters,
# then 0.0001; LEARNING_RATES="A B C" sets the three (lower ones for a network fine-tuned from
# another with --init-from, say). TREPAN names the binary (default: the release build, built if missing);
# FRAMES and SELECT_FRAMES the sets' sizes (3000 and 150).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 3 ] || { echo "usage: $0 SCENARIO OUT EPOCHS [trepan train options...]" >&2; exit 2; }
scenario=$1 out=$2 epochs=$3
shift 3
trepan=${TREPAN:-target/release/trepan}
[ -x "$trepan" ] || cargo build --release --locked

train_seed=$(scripts/seed-of.sh train)
select_seed=$(scripts/seed-of.sh select)

for set in train:"$train_seed":"${FRAMES:-3000}" select:"$select_seed":"${SELECT_FRAMES:-150}"; do
  IFS=: read -r name seed frames <<<"$set"
  if [ ! -f "$out/data/$name/annotations.json" ]; then
    "$trepan" dataset "$scenario" --seed "$seed" --frames "$frames" --full-completion-every 3 \
      --out "$out/data/$name"
  fi
done

read -r lr_first lr_middle lr_last <<<"${LEARNING_RATES:-0.001 0.0003 0.0001}"
for e in $(seq 1 "$epochs"); do
  [ -f "$out/epochs/$e/select.json" ] && continue
  if [ "$e" -le $(((epochs + 1) / 2)) ]; then lr=$lr_first
  elif [ "$e" -le $(((3 * epochs + 3) / 4)) ]; then lr=$lr_middle
  else lr=$lr_last
  fi
  resume=()
  [ -f "$out/run/state.json" ] && resume=(--resume)
  "$trepan" train --data "$out/data/train" --out "$out/run" "${resume[@]}" --epochs "$e" \
    --learning-rate "$lr" "$@"
  mkdir -p "$out/epochs/$e"
  cp "$out"/run/{model.json,model.bpk,train.json,state.json,data.json} "$out/epochs/$e/"
  "$trepan" eval --model "$out/epochs/$e" --data "$out/data/select" --json \
    >"$out/epochs/$e/select.json.tmp"
  mv "$out/epochs/$e/select.json.tmp" "$out/epochs/$e/select.json"
  echo "epoch $e (lr $lr): $(cat "$out/epochs/$e/select.json")"
done

best=$(for f in "$out"/epochs/*/select.json; do
  e=$(basename "$(dirname "$f")")
  mape=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["mape_percent"])' "$f")
  echo "$mape $e"
done | sort -g | head -1 | cut -d' ' -f2)
echo "best epoch on the select frames: $best"
if [ ! -f "$out/best/calibration.json" ]; then
  rm -rf "$out/best"
  cp -r "$out/epochs/$best" "$out/best"
  rm -f "$out/best/select.json"
  "$trepan" eval --model "$out/best" --data "$out/data/select" --record-selection
  calibrate_seed=$(scripts/seed-of.sh calibrate)
  "$trepan" calibrate "$scenario" --model "$out/best" --seed "$calibrate_seed" --trials 4 \
    --first-trial 0
  "$trepan" calibrate "${SPREAD_SCENARIO:-$scenario}" --model "$out/best" --seed "$calibrate_seed" \
    --trials 4 --first-trial 4 --evaluate --write-spread
fi
