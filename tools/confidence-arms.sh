#!/bin/bash
# The confidence of the kept pairs, rule against rule (docs/training.md, "The
# confidence of a kept pair"): the shipped weights, each learned mode (joint, the
# marginal product, the N × N marginal pool) twice, its K pairs scored by their
# probability (`:probability`, what every file has run with) and by the hit rule
# (`:hit`, `selection.confidence = "hit"`: the chance that a future drawn from the
# mode's own distribution over the N × N candidate pairs is a hit for the pair by the
# WOMD miss rule, the mean over 3/5/8 s). Both rules keep the same pairs, so minADE,
# minFDE and the miss rate cannot move; mAP, which ranks every scenario's predictions
# by their scores, and OverlapRate, which takes the most confident one, can.
#
# The rule, set before any set was scored (committed with this script): the hit rule
# becomes the default of every weights file if, for the joint model, on the held-out
# places, the held-out signalised places and the validation split, hit − probability
# in mAP (mean over 3/5/8 s) has a paired-bootstrap interval that excludes zero above
# it on at least one set and below it on none, and in OverlapRate (mean) an interval
# that excludes zero above it (worse) on none. The test split only reports the rule
# chosen, beside the other.
#
#   tools/confidence-arms.sh eval heldout|heldout-signals|val|test
set -e
cd "$(dirname "$0")/.."
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect
case "$2" in
heldout-signals) data=(--data datasets/heldout-signals --split val) ;;
heldout) data=(--data datasets/heldout --split val) ;;
val) data=(--data datasets/sumo --split val) ;;
test) data=(--data datasets/sumo --split test) ;;
*) sed -n '2,19p' "$0" >&2; exit 2 ;;
esac
case "$1" in
eval)
  W=weights/joint.safetensors
  models=()
  cis=()
  for mode in joint marginal marginal-pool; do
    name=${mode/-/_}
    models+=(--model $name=$W:$mode:probability --model ${name}_hit=$W:$mode:hit)
    cis+=(--ci ${name}_hit-$name)
  done
  $P eval "${data[@]}" "${models[@]}" "${cis[@]}" --ci joint_hit-marginal_hit --ci joint_hit-marginal_pool_hit
  ;;
*)
  sed -n '2,19p' "$0" >&2
  exit 2
  ;;
esac
