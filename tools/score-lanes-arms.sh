#!/bin/bash
# The lane features at the score head, arm against arm (docs/training.md, "The lane
# features at the score head"): two fine-tunes of the shipped marginal stage
# (weights/marginal-stage1.safetensors) as the recipe's `marginal` stage continues it,
# STEPS steps on the shipped recipe's data (datasets/sumo, places and signals, each
# batch's features computed from its scenarios), seed 0, alike but for the score head:
# - `none`: the shipped score head;
# - `lanes`: `--score-lanes`, its score head's first layer widened by three input rows
#   (each trajectory's target's lane direction and reachability) set to zero, so both
#   arms start from the same function.
# Side by side, a process each; then held-out Cologne (`--plan heldout-cities`) and the
# validation split score them (`eval` with the interval of lanes − none, and
# `diagnose`). The test split is not used.
#
# The rule, set before either arm trained: the lane features pay if, on held-out
# Cologne, (a) the turning agents' median score rank of the nearest of the M
# trajectories is lower by at least 2 places with them, and (b) the minFDE (mean over
# 3/5/8 s) interval of lanes − none lies below zero; and on the validation split the
# minFDE interval does not lie above zero. Then the full run with them
# (`RUN=score-lanes tools/places-run.sh train`) is worth its hours; an arm this short is
# not shipped.
#
# By that rule they paid, (a) at its edge: on Cologne the rank went 22 → 20 and minFDE
# mean [−0.228, −0.020] m; on val [−0.130, −0.015] m. mAP on Cologne fell, [−0.015,
# −0.000] (docs/training.md).
#
#   tools/score-lanes-arms.sh train [STEPS]   (default 1500) into runs/score-lanes-arms/<arm>
#   tools/score-lanes-arms.sh eval heldout-cities|val
set -e
cd "$(dirname "$0")/.."
OUT=runs/score-lanes-arms
ARMS="none lanes"
source tools/scored-sets.sh
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect

case "$1" in
train)
  steps=${2:-1500}
  dataset full sumo
  dataset places places
  dataset signals signals
  train_arm() {
    local flags=()
    if [ $1 = lanes ]; then
      test -e $OUT/$1/marginal-stage1.safetensors || tools/widen.py weights/marginal-stage1.safetensors $OUT/$1/marginal-stage1.safetensors --score-lanes
      flags=(--score-lanes)
    else
      cp -n weights/marginal-stage1.safetensors $OUT/$1/
    fi
    $P train --data datasets/sumo --data datasets/places --data datasets/signals \
      --train-features per-batch --out $OUT/$1 --stage marginal --joint-steps "$steps" \
      --eval-every 500 --val-limit 400 --seed 0 "${flags[@]}"
  }
  train_arms $OUT marginal.safetensors $ARMS
  ;;
eval)
  data=$(scored_set "$2" heldout-cities val)
  models=$(arm_models $OUT marginal.safetensors $ARMS)
  $P eval $data $models --ci lanes-none
  $P diagnose $data $models
  ;;
*)
  sed -n '2,28p' "$0" >&2
  exit 2
  ;;
esac
