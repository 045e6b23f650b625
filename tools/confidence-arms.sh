#!/bin/bash
# The confidence of the kept pairs, rule against rule (docs/training.md, "The
# confidence of a kept pair"): the weights shipped when it was chosen
# (experiments/polylines128, the run before the signalised places were added), each
# learned row of Table 1 (the
# joint model; the marginal baseline's product of top K and its N × N pool) scored
# by three rules (`selection.confidence`, the `:RULE` suffix of `--model`):
# - `probability`: each kept pair's probability (what every file has run with);
# - `hit`: the chance that a future drawn from the row's own distribution over the
#   N × N candidate pairs is a hit for the pair by the WOMD miss rule (mean 3/5/8 s);
# - `first-hit`: the chance that the pair is the first of the K, in the selection's
#   order, that such a future is a hit for — what mAP counts as the group's one true
#   positive (its later hits are false positives); the K chances sum to at most 1.
# Every rule keeps the same pairs, so minADE, minFDE and the miss rate cannot move;
# mAP, which ranks every scenario's predictions by their scores, and OverlapRate,
# which takes the most confident one, can.
#
# The rule that decides, set before the arm it judges was scored (for `hit` in
# ebfcd5e; for `first-hit` in the commit that added it, after `hit` had failed it): a
# rule becomes the default of every weights file if, for the joint model, on the
# held-out places, the held-out signalised places and the validation split, rule −
# probability in mAP (mean over 3/5/8 s) has a paired-bootstrap interval that
# excludes zero above it on at least one set and below it on none, and in
# OverlapRate (mean) an interval that excludes zero above it (worse) on none. The
# test split only reports the rule chosen, beside the others.
#
# `hit` failed: joint mAP (mean) on the held-out places 0.076 → 0.062 [−0.027,
# −0.004], on the held-out signalised places 0.093 → 0.080 [−0.021, −0.001]. A pair
# among near ones is a likelier hit, but so are the other kept pairs near it, and
# only a group's first hit is a true positive.
#
# `first-hit` passed, and is the default: joint mAP (mean) on the held-out places
# 0.076 → 0.089 [+0.002, +0.028], on the held-out signalised places 0.093 → 0.118
# [+0.015, +0.038], on the validation split 0.094 → 0.107 [+0.004, +0.024];
# OverlapRate (mean) [−0.007, +0.008], [−0.001, +0.007], [−0.006, +0.005].
#
#   tools/confidence-arms.sh eval heldout|heldout-signals|val|test [EVAL FLAGS…]
set -e
cd "$(dirname "$0")/.."
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect
source tools/scored-sets.sh
case "$1" in
eval)
  # Table 1's rows: the joint model, and the equal-steps marginal baseline's product
  # of top K and its N × N pool.
  models=()
  cis=()
  w=experiments/polylines128
  for row in joint:$w/joint.safetensors:joint marginal:$w/marginal.safetensors:marginal \
    marginal_pool:$w/marginal.safetensors:marginal-pool; do
    name=${row%%:*}
    spec=${row#*:}
    models+=(--model $name=$spec:probability --model ${name}_hit=$spec:hit
      --model ${name}_first=$spec:first-hit)
    cis+=(--ci ${name}_hit-$name --ci ${name}_first-$name)
  done
  data=($(scored_set "$2" heldout heldout-signals val test))
  $P eval "${data[@]}" "${models[@]}" "${cis[@]}" --ci joint_first-marginal_first \
    --ci joint_first-marginal_pool_first "${@:3}"
  ;;
*)
  sed -n '2,37p' "$0" >&2
  exit 2
  ;;
esac
