#!/bin/bash
# The route time among the targets' lane features, arm against arm (docs/training.md,
# "The route time"): each target's lane features end with the time the way to it
# takes at the speed limits of the lanes it drives (`--route-time`, docs/model.md).
# Two fine-tunes of the shipped marginal stage (weights/marginal-stage1.safetensors)
# as the recipe's `marginal` stage continues it, STEPS steps on two of the shipped
# recipe's three datasets (datasets/sumo and places, each batch's features computed
# from its scenarios: the signalised places take another hour to build on 2 cores, and
# an arm only decides whether the full run is worth its hours), seed 0, both with the
# lane features at the score head (`--score-lanes`, which paid in
# tools/score-lanes-arms.sh), alike but for the time:
# - `lanes`: `--score-lanes`, the score head's first layer widened by three zero input
#   rows (tools/widen.py);
# - `route`: `--score-lanes --route-time`, the score head's widened by four and the
#   target head's by one, all zero,
# so both arms start from the shipped function. Side by side, a process each; then
# held-out Cologne (`--plan heldout-cities`) and the validation split score them
# (`eval` with the interval of route − lanes, `diagnose`, and `targets` for the turns'
# candidates by branch and by who goes first). The test split is not used.
#
# The rule, set before either arm trained: the route time pays if, on held-out
# Cologne, (a) the minFDE interval (marginal mode, mean over 3/5/8 s, route − lanes)
# lies below zero and (b) the mAP interval does not lie below zero; and (c) on the
# validation split the minFDE interval does not lie above zero. Then the full run with
# it (the shipped recipe with `--score-lanes --route-time`) is worth its hours; an arm
# this short is not shipped. `targets`' turn tables are reported beside it and decide
# nothing.
#
# By that rule it did not pay: (b) and (c) held (val minFDE [−0.135, −0.046] m, mAP
# [+0.001, +0.015]), but on Cologne the minFDE interval was [−0.122, +0.041] m. With
# SEED=1 the val gain did not repeat (minFDE [−0.026, +0.092] m; docs/training.md).
#
#   tools/route-time-arms.sh train [STEPS]   (default 1500) into runs/route-time-arms/<arm>
#   tools/route-time-arms.sh eval heldout-cities|val
set -e
cd "$(dirname "$0")/.."
# SEED=S (default 0) trains and scores the arms of another seed, in runs/route-time-arms-seedS.
SEED=${SEED:-0}
OUT=runs/route-time-arms
[ "$SEED" = 0 ] || OUT=$OUT-seed$SEED
ARMS="lanes route"
source tools/scored-sets.sh
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect

case "$1" in
train)
  steps=${2:-1500}
  dataset full sumo
  dataset places places
  train_arm() {
    local flags=(--score-lanes)
    test $1 = route && flags+=(--route-time)
    test -e $OUT/$1/marginal-stage1.safetensors ||
      tools/widen.py weights/marginal-stage1.safetensors $OUT/$1/marginal-stage1.safetensors "${flags[@]}"
    $P train --data datasets/sumo --data datasets/places \
      --train-features per-batch --out $OUT/$1 --stage marginal --joint-steps "$steps" \
      --eval-every 500 --val-limit 400 --seed "$SEED" "${flags[@]}"
  }
  train_arms $OUT marginal.safetensors $ARMS
  ;;
eval)
  data=$(scored_set "$2" heldout-cities val)
  models=$(arm_models $OUT marginal.safetensors $ARMS)
  $P eval $data $models --ci route-lanes
  $P diagnose $data $models
  $P targets $data --model $OUT/lanes/marginal.safetensors --model $OUT/route/marginal.safetensors
  ;;
*)
  sed -n '2,34p' "$0" >&2
  exit 2
  ;;
esac
