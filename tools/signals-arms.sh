#!/bin/bash
# Signalised places in training, arm against arm (docs/training.md, "Signalised places
# in training"): joint stages of STEPS steps from the shipped marginal stage
# (weights/marginal-stage1.safetensors, 128 polylines), seed 0, alike but for the data —
# `control` on the shipped run's training pairs (datasets/sumo and datasets/places),
# `signals` on those and datasets/signals (`cargo xtask dataset --plan signals`). One
# after the other: each holds its training set in memory (13–17 GB). Then the held-out
# signalised places (`--plan heldout-signals`), the held-out places and the validation
# split score them beside each other (`eval` and `diagnose`). The test split is not used.
#
#   tools/signals-arms.sh data                 the three datasets it needs
#   tools/signals-arms.sh train [STEPS]        (default 1500) into runs/signals-arms/<arm>
#   tools/signals-arms.sh eval heldout-signals|heldout|val
set -e
cd "$(dirname "$0")/.."
OUT=runs/signals-arms
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect
dataset() {
  test -f datasets/$2/manifest.json || cargo xtask dataset --plan $1
}
case "$1" in
data)
  dataset places places
  dataset signals signals
  dataset heldout-signals heldout-signals
  ;;
train)
  steps=${2:-1500}
  for arm in control signals; do
    data=(--data datasets/sumo --data datasets/places)
    [ $arm = signals ] && data+=(--data datasets/signals)
    mkdir -p $OUT/$arm
    test -e $OUT/$arm/joint.safetensors && continue
    cp -n weights/marginal-stage1.safetensors $OUT/$arm/
    $P train "${data[@]}" --out $OUT/$arm --stage joint --joint-steps "$steps" \
      --eval-every 500 --seed 0 > $OUT/$arm/train.log 2>&1
  done
  ;;
eval)
  case "$2" in
  heldout-signals) data="--data datasets/heldout-signals --split val" ;;
  heldout) data="--data datasets/heldout --split val" ;;
  val) data="--data datasets/sumo --split val" ;;
  *) echo "usage: $0 eval heldout-signals|heldout|val" >&2; exit 2 ;;
  esac
  models=(--model control=$OUT/control/joint.safetensors --model signals=$OUT/signals/joint.safetensors)
  $P eval $data "${models[@]}" --model kinematic --ci signals-control --by-network
  $P diagnose $data "${models[@]}" --by-network
  ;;
*)
  sed -n '2,13p' "$0" >&2
  exit 2
  ;;
esac
