#!/bin/bash
# A real city in training, arm against arm (docs/training.md, "A real city in
# training"): joint stages of STEPS steps from the shipped marginal stage
# (experiments/signals-long/marginal-stage1.safetensors, 128 polylines), seed 0, each
# batch's features computed from its scenarios, alike but for the data:
# - `control` on datasets/signals (`cargo xtask dataset --plan signals`, 16,460 pairs:
#   signalised random layouts and SUMO's signalised designs);
# - `city` on datasets/signals and datasets/cities (`--plan cities`: RESCO's Ingolstadt,
#   a real signalised city, eight demand seeds, 10,810 pairs).
# Side by side, a process each; then the held-out Cologne networks (`--plan
# heldout-cities`), the held-out signalised places and the held-out places score them
# beside each other and beside the shipped joint model (`eval` and `diagnose`). Neither
# arm validates while it trains (neither dataset has a val split), and the test split
# is not used.
#
# The rule, set before either arm trained: the real city pays if, on the held-out
# Cologne networks, `city` beats `control` on minFDE (mean over 3/5/8 s) or on mAP
# (mean) with its paired-bootstrap interval excluding zero, and on the held-out
# signalised places neither interval excludes zero against it. Then the full run that
# adds it (`RUN=cities tools/places-run.sh train`) is worth its six hours; an arm this
# short is not shipped.
#
# By that rule it paid: on Cologne city − control, minFDE mean [−0.808, −0.358] m, mAP
# level; on the held-out signalised places both level (docs/training.md).
#
#   tools/cities-arms.sh train [STEPS]   (default 1500) into runs/cities-arms/<arm>
#   tools/cities-arms.sh eval heldout-cities|heldout-signals|heldout
set -e
cd "$(dirname "$0")/.."
OUT=runs/cities-arms
ARMS="control city"
source tools/scored-sets.sh
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect
case "$1" in
train)
  steps=${2:-1500}
  dataset signals signals
  dataset cities cities
  train_arm() {
    local data=(--data datasets/signals)
    [ $1 = city ] && data+=(--data datasets/cities)
    cp -n experiments/signals-long/marginal-stage1.safetensors $OUT/$1/
    # One core each: the two arms share the machine's two.
    RAYON_NUM_THREADS=1 $P train "${data[@]}" --out $OUT/$1 --stage joint \
      --joint-steps "$steps" --eval-every 500 --seed 0 --max-polylines 128 \
      --train-features per-batch
  }
  train_arms $OUT joint.safetensors $ARMS
  ;;
eval)
  data=$(scored_set "$2" heldout-cities heldout-signals heldout)
  models="--model shipped=weights/joint.safetensors $(arm_models $OUT joint.safetensors $ARMS)"
  $P eval $data $models --ci city-control --ci city-shipped --by-network
  $P diagnose $data $models --by-network
  ;;
*)
  sed -n '2,27p' "$0" >&2
  exit 2
  ;;
esac
