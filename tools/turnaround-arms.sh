#!/bin/bash
# Places that turn around, arm against arm (docs/training.md, "The agents that turn
# around"): on held-out Cologne a sixth of the agents turn around and carry two fifths
# of the error at 8 s, and the generated places, built `--no-turnarounds`, hold none.
# `cargo xtask dataset --plan places-turnarounds` builds the places' 36 layouts (the
# same netgenerate seeds and hours) with their turnaround connections kept; SUMO's
# routing then drives them where a route needs one (11.5 % of seed 1001's agents turn
# around, none in the places' build of the same layout).
# Two fine-tunes of the shipped joint model (weights/joint.safetensors, joint block and
# ψ included) as the recipe's `joint` stage trains it, STEPS steps, seed 0 (SEED below),
# alike but for the places:
# - `plain`: datasets/sumo, datasets/places and datasets/signals, the shipped recipe's;
# - `turns`: datasets/sumo, datasets/places-turnarounds and datasets/signals,
# each batch's features computed from its scenarios. Side by side, a process each; then
# held-out Cologne (`--plan heldout-cities`), the held-out places and the validation
# split score them in joint mode (`eval` with the interval of turns − plain, and
# tools/turnarounds.py for the agents that turn around). The test split is not used.
#
# The rule, set before either arm trained: the places that turn around pay if (a) on
# held-out Cologne, of the agents that turn around (tools/turnarounds.py), the share
# with a turnaround among their N candidates is higher with them by at least 5 points
# and the mean best-of-K endpoint error at 8 s lower by at least 1 m; (b) on held-out
# Cologne the minFDE interval (joint mode, mean over 3/5/8 s, turns − plain) does not
# lie above zero and the mAP interval does not lie below zero; and (c) on the held-out
# places and on the validation split the minFDE interval does not lie above zero. Then
# a full run with places-turnarounds in place of the places is worth its hours; an arm
# this short is not shipped.
#
# By that rule they pay: (a) on Cologne a turnaround among the candidates of 68.8 % of
# the agents that turn around (52.6 % plain), their mean best-of-K error at 8 s 20.80 m
# (29.02 m); (b) Cologne's minFDE interval [−0.896, −0.432], mAP [−0.014, +0.011]; (c)
# the held-out places' [−0.055, +0.175], val's [−0.089, +0.117] (docs/training.md).
#
#   tools/turnaround-arms.sh train         into runs/turnaround-arms/<arm>
#   tools/turnaround-arms.sh eval heldout-cities|heldout|val
#   tools/turnaround-arms.sh turnarounds   tools/turnarounds.py on Cologne and val
set -e
cd "$(dirname "$0")/.."
# SEED=S (default 0) and STEPS=N (default 800) train and score the arms of another seed
# or length, in runs/turnaround-arms-seedS or runs/turnaround-arms-stepsN.
SEED=${SEED:-0}
STEPS=${STEPS:-800}
OUT=runs/turnaround-arms
[ "$SEED" = 0 ] || OUT=$OUT-seed$SEED
[ "$STEPS" = 800 ] || OUT=$OUT-steps$STEPS
ARMS="plain turns"
source tools/scored-sets.sh
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect

case "$1" in
train)
  dataset full sumo
  dataset places places
  dataset places-turnarounds places-turnarounds
  dataset signals signals
  train_arm() {
    local places=places
    test $1 = turns && places=places-turnarounds
    # A joint file where the marginal stage would be: the joint stage fine-tunes it.
    test -e $OUT/$1/marginal-stage1.safetensors || cp weights/joint.safetensors $OUT/$1/marginal-stage1.safetensors
    $P train --data datasets/sumo --data datasets/$places --data datasets/signals \
      --train-features per-batch --out $OUT/$1 --stage joint --joint-steps "$STEPS" \
      --eval-every 400 --val-limit 400 --seed "$SEED"
  }
  train_arms $OUT joint.safetensors $ARMS
  ;;
eval)
  data=$(scored_set "$2" heldout-cities heldout val)
  models=$(arm_models $OUT joint.safetensors $ARMS)
  $P eval $data $models --mode joint --ci turns-plain
  ;;
turnarounds)
  models=$(arm_models $OUT joint.safetensors $ARMS)
  tools/turnarounds.py datasets/heldout-cities datasets/sumo $models
  ;;
*)
  sed -n '2,36p' "$0" >&2
  exit 2
  ;;
esac
