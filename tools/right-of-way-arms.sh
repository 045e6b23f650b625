#!/bin/bash
# The junction's rule among the targets' lane features, arm against arm
# (docs/training.md, "The right of way as an input"): each target's lane features end
# with whether the first junction lane of the way to it gives way to a lane the other
# agent of the pair can reach, and whether one of those gives way to it
# (`--right-of-way`, docs/model.md; scenario format 2's `Lane::yields_to`). Two
# fine-tunes of the shipped marginal stage (weights/marginal-stage1.safetensors) as
# the recipe's `marginal` stage continues it, STEPS steps on the shipped recipe's
# three datasets (datasets/sumo, places and signals, all given the rule; each batch's
# features computed from its scenarios), seed 0 (SEED below), both with the lane
# features at the score head (`--score-lanes`, which paid in
# tools/score-lanes-arms.sh), alike but for the rule:
# - `lanes`: `--score-lanes`, the score head's first layer widened by three zero input
#   rows (tools/widen.py);
# - `rule`: `--score-lanes --right-of-way`, the score head's widened by five and the
#   target head's by two, all zero,
# so both arms start from the shipped function. The marginal stage suffices: the rule
# reaches each agent's own targets and trajectories, and the marginal product's top
# pair is each agent's top trajectory. Side by side, a process each; then held-out
# Cologne (`--plan heldout-cities`) and the validation split score them (`eval` with
# the interval of rule − lanes, and tools/link-priority.py for who goes first). The
# test split is not used.
#
# The rule, set before either arm trained: the right of way pays if (a) on held-out
# Cologne, of the pairs where only the junction's rule tells who goes first (both go
# straight on or both turn; tools/link-priority.py), the share whose top pair has the
# truth's order is higher with it by at least 5 points; (b) on held-out Cologne the
# minFDE interval (marginal mode, mean over 3/5/8 s, rule − lanes) does not lie above
# zero and the mAP interval does not lie below zero; and (c) on the validation split
# the minFDE interval does not lie above zero. Then the full run with it is worth its
# hours; an arm this short is not shipped.
#
# By that rule it did not pay: (b) and (c) held (Cologne minFDE [−0.198, −0.010] m, mAP
# [−0.001, +0.013]; val minFDE [−0.059, +0.048] m), but (a) rose by 2.7 points (64.9 →
# 67.6 % of 222 pairs). With SEED=1 the order rose by 2.7 points again, and the minFDE
# gain did not repeat (docs/training.md).
#
#   tools/right-of-way-arms.sh train [STEPS]   (default 1500) into runs/right-of-way-arms/<arm>
#   tools/right-of-way-arms.sh eval heldout-cities|val
#   tools/right-of-way-arms.sh order            tools/link-priority.py on Cologne and val
set -e
cd "$(dirname "$0")/.."
# SEED=S (default 0) trains and scores the arms of another seed, in runs/right-of-way-arms-seedS.
SEED=${SEED:-0}
OUT=runs/right-of-way-arms
[ "$SEED" = 0 ] || OUT=$OUT-seed$SEED
ARMS="lanes rule"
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
    local flags=(--score-lanes)
    test $1 = rule && flags+=(--right-of-way)
    test -e $OUT/$1/marginal-stage1.safetensors ||
      tools/widen.py weights/marginal-stage1.safetensors $OUT/$1/marginal-stage1.safetensors "${flags[@]}"
    $P train --data datasets/sumo --data datasets/places --data datasets/signals \
      --train-features per-batch --out $OUT/$1 --stage marginal --joint-steps "$steps" \
      --eval-every 500 --val-limit 400 --seed "$SEED" "${flags[@]}"
  }
  train_arms $OUT marginal.safetensors $ARMS
  ;;
eval)
  data=$(scored_set "$2" heldout-cities val)
  models=$(arm_models $OUT marginal.safetensors $ARMS)
  $P eval $data $models --ci rule-lanes
  ;;
order)
  models=$(arm_models $OUT marginal.safetensors $ARMS)
  tools/link-priority.py datasets/heldout-cities datasets/sumo $models
  ;;
*)
  sed -n '2,40p' "$0" >&2
  exit 2
  ;;
esac
