#!/bin/bash
# The junction's rule between two candidates at ψ, arm against arm (docs/training.md,
# "The right of way between two candidates"): ψ reads, per candidate pair, whether the
# link of the way to one candidate's target gives way to the other's, and the other
# way round (`--pair-rule`, docs/model.md; scenario format 2's `Lane::yields_to`).
# Two fine-tunes of the shipped joint model (weights/joint.safetensors, joint block and
# ψ included) as the recipe's `joint` stage trains it, STEPS steps on the shipped
# recipe's three datasets (datasets/sumo, places and signals, all given the rule; each
# batch's features computed from its scenarios), seed 0 (SEED below), alike but for
# the rule:
# - `plain`: the shipped joint model as it is;
# - `rule`: `--pair-rule`, ψ's first layer widened by two zero input rows
#   (tools/widen.py),
# so both arms start from the shipped function. Side by side, a process each; then
# held-out Cologne (`--plan heldout-cities`) and the validation split score them in
# joint mode (`eval` with the interval of rule − plain, and tools/link-priority.py for
# who goes first). The test split is not used.
#
# The rule, set before either arm trained: the rule at ψ pays if (a) on held-out
# Cologne, of the pairs where only the junction's rule tells who goes first (both go
# straight on or both turn; tools/link-priority.py), the share whose top pair has the
# truth's order is higher with it by at least 5 points; (b) on held-out Cologne the
# minFDE interval (joint mode, mean over 3/5/8 s, rule − plain) does not lie above zero
# and the mAP interval does not lie below zero; and (c) on the validation split the
# minFDE interval does not lie above zero. Then a full run with it is worth its hours;
# an arm this short is not shipped.
#
# By that rule it did not pay at 800 steps: (b) and (c) held, but (a) fell by 0.9
# points (74.3 → 73.4 % of 222 pairs). The two new rows of ψ did move (mean |w| 0.06,
# the size of a trajectory coordinate's row). Whether they need more steps: the same
# two arms at STEPS=3000, by the same rule, set before they trained: it did not pay
# either ((a) 69.8 → 68.0 %; (b) and (c) held; docs/training.md).
#
#   tools/pair-rule-arms.sh train   into runs/pair-rule-arms/<arm>
#   tools/pair-rule-arms.sh eval heldout-cities|val
#   tools/pair-rule-arms.sh order   tools/link-priority.py on Cologne and val
set -e
cd "$(dirname "$0")/.."
# SEED=S (default 0) and STEPS=N (default 800) train and score the arms of another seed
# or length, in runs/pair-rule-arms-seedS or runs/pair-rule-arms-stepsN.
SEED=${SEED:-0}
STEPS=${STEPS:-800}
OUT=runs/pair-rule-arms
[ "$SEED" = 0 ] || OUT=$OUT-seed$SEED
[ "$STEPS" = 800 ] || OUT=$OUT-steps$STEPS
ARMS="plain rule"
source tools/scored-sets.sh
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect

case "$1" in
train)
  steps=$STEPS
  dataset full sumo
  dataset places places
  dataset signals signals
  train_arm() {
    local flags=()
    test $1 = rule && flags+=(--pair-rule)
    # A joint file where the marginal stage would be: the joint stage fine-tunes it.
    if [ ! -e $OUT/$1/marginal-stage1.safetensors ]; then
      if [ $1 = rule ]; then
        tools/widen.py weights/joint.safetensors $OUT/$1/marginal-stage1.safetensors --pair-rule
      else
        cp weights/joint.safetensors $OUT/$1/marginal-stage1.safetensors
      fi
    fi
    $P train --data datasets/sumo --data datasets/places --data datasets/signals \
      --train-features per-batch --out $OUT/$1 --stage joint --joint-steps "$steps" \
      --eval-every 400 --val-limit 400 --seed "$SEED" "${flags[@]}"
  }
  train_arms $OUT joint.safetensors $ARMS
  ;;
eval)
  data=$(scored_set "$2" heldout-cities val)
  models=$(arm_models $OUT joint.safetensors $ARMS)
  $P eval $data $models --mode joint --ci rule-plain
  ;;
order)
  models=$(arm_models $OUT joint.safetensors $ARMS)
  tools/link-priority.py datasets/heldout-cities datasets/sumo $models
  ;;
*)
  sed -n '2,36p' "$0" >&2
  exit 2
  ;;
esac
