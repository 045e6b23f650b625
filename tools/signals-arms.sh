#!/bin/bash
# Signalised places in training, arm against arm (docs/training.md, "Signalised places
# in training"): joint stages of STEPS steps from the marginal stage shipped then
# (experiments/polylines128/marginal-stage1.safetensors, 128 polylines), seed 0, alike
# but for the data:
# - `control` on the shipped run's (datasets/sumo and datasets/places), 40,991 pairs;
# - `signals` on datasets/sumo, all of datasets/signals (`cargo xtask dataset --plan
#   signals`, 16,448 pairs) and the first 3,532 pairs of datasets/places, cut at the
#   control arm's count: signalised places in place of most of the unsignalised ones
#   (its features held, 0.39 MB a pair at 128 polylines: the 57,439 pairs of all three
#   would not fit this machine's 24 GB);
# - `added` on all three, 57,439 pairs, their features computed batch by batch
#   (`--train-features per-batch`): signalised places beside the unsignalised ones.
# One after the other, then the held-out signalised places (`--plan heldout-signals`),
# the held-out places and the validation split score them beside each other (`eval`
# and `diagnose`). The test split is not used.
#
# The rule, set before the arm it judges was scored (for `signals` in 9694ea3, for
# `added` before its training): the signalised places pay if, on the held-out
# signalised places, the arm beats control on minFDE (mean over 3/5/8 s) or on mAP
# (mean) with its paired-bootstrap interval excluding zero, and on the held-out places
# neither interval excludes zero against it. Then the next full run trains on them; an
# arm this short is not shipped.
#
# `added` paid by that rule, so `full` trains the shipped run's recipe (`cargo xtask
# train`: 8,000 + 8,000 steps, seed 0, the three later stages side by side) on all three
# datasets into runs/signals-full, resuming from its checkpoints when run again. The
# rule that decides whether its weights replace the shipped ones, set before it
# trained: on the held-out signalised places its joint model beats the shipped one on
# minFDE or mAP (mean over 3/5/8 s) with the paired-bootstrap interval excluding zero,
# and on the held-out places and on val neither interval excludes zero against it
# (`choose heldout-signals|heldout|val`). The test split only reports the one chosen.
#
#   tools/signals-arms.sh data                 the three datasets it needs
#   tools/signals-arms.sh train [STEPS]        (default 1500) into runs/signals-arms/<arm>
#   tools/signals-arms.sh eval heldout-signals|heldout|val
#   tools/signals-arms.sh full                 the full run, into runs/signals-full
#   tools/signals-arms.sh keep                 its finished stages and the checkpoints of
#                                              those cut off, into experiments/signals-full
#   tools/signals-arms.sh choose heldout-signals|heldout|val
set -e
cd "$(dirname "$0")/.."
OUT=runs/signals-arms
# The full run trains in runs/signals-full and keeps its finished stages and the
# checkpoints of the ones cut off in experiments/signals-full (`keep`), which git
# tracks: a run that outlives its machine goes on from there.
source tools/kept-run.sh
source tools/scored-sets.sh
FULL=runs/signals-full
FULL_KEEP=experiments/signals-full
FULL_STAGES="marginal-stage1 joint marginal joint-no-candidates"
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect
case "$1" in
data)
  dataset places places
  dataset signals signals
  dataset heldout-signals heldout-signals
  ;;
train)
  steps=${2:-1500}
  for arm in control signals added; do
    data=(--data datasets/sumo --data datasets/places)
    # The training pairs in --data order, cut at the control arm's count.
    [ $arm = signals ] && data=(--data datasets/sumo --data datasets/signals --data datasets/places
      --train-limit 40991)
    [ $arm = added ] && data=(--data datasets/sumo --data datasets/places --data datasets/signals
      --train-features per-batch)
    mkdir -p $OUT/$arm
    test -e $OUT/$arm/joint.safetensors && continue
    cp -n experiments/polylines128/marginal-stage1.safetensors $OUT/$arm/
    $P train "${data[@]}" --out $OUT/$arm --stage joint --joint-steps "$steps" \
      --eval-every 500 --seed 0 > $OUT/$arm/train.log 2>&1
  done
  ;;
eval)
  data=$(scored_set "$2" heldout-signals heldout val)
  models=()
  for arm in control signals added; do
    models+=(--model $arm=$OUT/$arm/joint.safetensors)
  done
  $P eval $data "${models[@]}" --model kinematic --ci signals-control --ci added-control --by-network
  $P diagnose $data "${models[@]}" --by-network
  ;;
full)
  restore_run $FULL $FULL_KEEP
  $P train --data datasets/sumo --data datasets/places --data datasets/signals \
    --train-features per-batch --out $FULL --marginal-steps 8000 --joint-steps 8000 \
    --eval-every 500 --seed 0 --side-by-side >> $FULL/train.log 2>&1
  keep_run $FULL $FULL_KEEP $FULL_STAGES
  ;;
keep)
  keep_run $FULL $FULL_KEEP $FULL_STAGES
  ;;
choose)
  data=$(scored_set "$2" heldout-signals heldout val)
  # Against the joint model shipped when it was chosen (it ships now: weights/).
  models=(--model shipped=experiments/polylines128/joint.safetensors
    --model full=$FULL/joint.safetensors)
  $P eval $data "${models[@]}" --model kinematic --ci full-shipped --by-network
  $P diagnose $data "${models[@]}" --by-network
  ;;
*)
  sed -n '2,40p' "$0" >&2
  exit 2
  ;;
esac
