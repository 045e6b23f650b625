#!/bin/bash
# The place-diverse run (docs/training.md "Place diversity in training"): the shipped
# recipe's stages, steps and seed on the training split plus 36 random layouts
# (`cargo xtask dataset --plan places`), chosen on the held-out places
# (`--plan heldout`), reported on the Berlin test split.
#
#   tools/places-run.sh train [STAGE…]   the stages (default: all four): the marginal stage,
#                                        then the others side by side
#   tools/places-run.sh keep             copies the finished stages and the checkpoint
#                                        of a stage cut off to experiments/places as well
#   tools/places-run.sh eval SET [ARG…]  Table 1's rows and the scorers' diagnosis on
#                                        SET = heldout-cities | heldout | val | test, the
#                                        joint model of the run before beside them
#                                        (PREVIOUS below); ARGs go to `eval`
#                                        (`--avoid-overlap off`: the score-only selection)
#   tools/places-run.sh choose SET       the run's joint model against the shipped one
#                                        (weights/) on SET = heldout-cities |
#                                        heldout-signals | heldout | val, with the
#                                        intervals of run − shipped
#   tools/places-run.sh ship [DIR]       makes DIR's four stages (default: runs/places) the
#                                        shipped weights: copies them to weights/, records
#                                        their metrics on the shipped test shard
#                                        (weights/shipped-metrics.json) and renders the
#                                        five pictures of docs/img; the docs' tables are
#                                        written by hand, from `eval`
#
# Resumable across machines: a missing dataset is built, a stage whose weights are in
# runs/places or experiments/places is kept, a stage cut off resumes from its checkpoint
# (runs/places/checkpoints). Each finished stage is copied to experiments/places, which
# is tracked, so a run can go on from a fresh clone; so is a checkpoint after `keep`.
#
# RUN=places is the recipe at 64 polylines per agent (shipped until the run at 128
# replaced it); RUN=polylines128 runs the same recipe with 128 polylines, the default
# config's (docs/model.md, "Target candidates": the share of endpoints the cap keeps),
# into runs/polylines128 and experiments/polylines128 (shipped until the signalised run
# replaced it); its `eval` puts the run at 64 (experiments/places) beside it as
# `previous`.
# RUN=signals-full is the run `tools/signals-arms.sh full` trains (the same recipe, the
# signalised places added, each batch's features computed from its scenarios), shipped
# until the run at 12,000 steps replaced it; its `eval` puts the run at 128
# (experiments/polylines128) beside it as `previous`.
# RUN=signals-long is signals-full's recipe at 12,000 steps a stage: none of
# signals-full's stages improved by less than 2 % over its last quarter, and 12,000
# steps are 3.2 epochs of its 59,379 pairs, as many as the run before it trained on its
# 40,991 (two of whose stages met the rule). `eval` puts the run shipped
# before it (experiments/signals-full) beside it. The rule that decides whether it replaces the
# shipped weights, set before it trained: on each of the held-out signalised places,
# the held-out places and val (`choose`), neither its minFDE nor its mAP interval
# (mean over 3/5/8 s, run − shipped) excludes zero against it. The test split only
# reports it. By that rule it replaced them: the shipped weights.
# RUN=cities is signals-long's recipe with a real city added to the training data
# (`cargo xtask dataset --plan cities`: RESCO's Ingolstadt, 10,810 pairs): on the
# held-out Cologne networks (`--plan heldout-cities`) the shipped scorers are as near
# chance as on Berlin (docs/training.md, "On real cities the model has not seen"). Its
# `eval` puts signals-long beside it. The rule that decides whether it replaces the
# shipped weights, set before it trains: on each of the held-out cities, the held-out
# signalised places, the held-out places and val (`choose`), neither its minFDE nor its
# mAP interval (mean over 3/5/8 s, run − shipped) excludes zero against it. The test
# split only reports it. Before it, a short arm (tools/cities-arms.sh) found by a rule
# of its own that the city pays on Cologne. By its rule it did not replace them: its mAP
# on the held-out places is lower (experiments/cities/reports/choose.txt).
# RUN=score-lanes is signals-long's recipe with the score head reading each
# trajectory's target's lane direction and reachability (`--score-lanes`,
# docs/model.md): on a real city the shipped trajectory scorer ranks a turning agent's
# nearest trajectory at chance, and two fine-tunes of the shipped marginal stage
# (tools/score-lanes-arms.sh) found by a rule of their own that the lane features pay
# on Cologne (docs/training.md, "The lane features at the score head"). Its `eval` puts
# signals-long beside it. The rule that decides whether it replaces the shipped
# weights, set before it trains: on each of the held-out cities, the held-out
# signalised places, the held-out places and val (`choose`), neither its minFDE nor its
# mAP interval (mean over 3/5/8 s, run − shipped) excludes zero against it, and on the
# held-out cities its joint minFDE interval excludes zero in its favour. The test split
# only reports it. By that rule it did not replace them: no interval lies against it,
# but on the held-out cities its minFDE interval reaches zero ([−0.230, +0.172];
# experiments/score-lanes/reports/choose-heldout-cities.txt).
# RUN=places-turnarounds is signals-long's recipe with the places built with their
# turnarounds (`cargo xtask dataset --plan places-turnarounds`) in place of the places:
# on a real city a sixth of the agents turn around, and two fine-tunes of the shipped
# joint model (tools/turnaround-arms.sh) found by a rule of their own that these places
# pay on Cologne (docs/training.md, "The agents that turn around"). Its `eval` puts
# signals-long beside it. The rule that decides whether it replaces the shipped
# weights, set before it trains: on each of the held-out cities, the held-out
# signalised places, the held-out places and val (`choose`), neither its minFDE nor its
# mAP interval (mean over 3/5/8 s, run − shipped) excludes zero against it, and on the
# held-out cities its joint minFDE interval excludes zero in its favour. The test split
# only reports it.
set -e
cd "$(dirname "$0")/.."
RUN=${RUN:-places}
STEPS=8000
# The generated places each run trains on beside datasets/sumo (a plan's name and its
# directory's).
PLACES=places
case $RUN in
places) RECIPE=(--max-polylines 64) PREVIOUS=experiments/training-split ;;
polylines128) RECIPE=(--max-polylines 128) PREVIOUS=experiments/places ;;
signals-full)
  RECIPE=(--max-polylines 128 --data datasets/signals --train-features per-batch)
  PREVIOUS=experiments/polylines128 ;;
signals-long)
  RECIPE=(--max-polylines 128 --data datasets/signals --train-features per-batch)
  STEPS=12000 PREVIOUS=experiments/signals-full ;;
cities)
  RECIPE=(--max-polylines 128 --data datasets/signals --data datasets/cities --train-features per-batch)
  STEPS=12000 PREVIOUS=experiments/signals-long ;;
score-lanes)
  RECIPE=(--max-polylines 128 --data datasets/signals --train-features per-batch --score-lanes)
  STEPS=12000 PREVIOUS=experiments/signals-long ;;
places-turnarounds)
  RECIPE=(--max-polylines 128 --data datasets/signals --train-features per-batch)
  STEPS=12000 PLACES=places-turnarounds PREVIOUS=experiments/signals-long ;;
*) echo "RUN=$RUN: the runs are places, polylines128, signals-full, signals-long, cities, score-lanes and places-turnarounds" >&2; exit 2 ;;
esac
OUT=runs/$RUN
KEEP=experiments/$RUN
# `keep` only copies files: it needs no build, and must not replace the binary a
# running `train` goes on with.
[ "$1" = keep ] || cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect
source tools/kept-run.sh
source tools/scored-sets.sh
restore_run $OUT $KEEP

STAGES="marginal-stage1 joint marginal joint-no-candidates"

case "$1" in
train)
  shift
  dataset full sumo
  dataset $PLACES $PLACES
  case $RUN in signals-* | cities | score-lanes | places-turnarounds) dataset signals signals ;; esac
  case $RUN in cities) dataset cities cities ;; esac
  stages=${*:-$STAGES}
  train=(train --data datasets/sumo --data datasets/$PLACES --out $OUT
    --marginal-steps $STEPS --joint-steps $STEPS --eval-every 500 --seed 0 "${RECIPE[@]}")
  keep() {
    keep_stages $OUT $KEEP "$@"
  }
  # The marginal stage first; the stages from it side by side in one process (a thread
  # each, one copy of the training set: about 12.5 GB).
  later=()
  for stage in $stages; do
    if [ $stage = marginal-stage1 ]; then
      if ! test -e $OUT/marginal-stage1.safetensors; then
        $P "${train[@]}" --stage marginal-stage1
        keep marginal-stage1
      fi
    else
      later+=($stage)
    fi
  done
  if [ ${#later[@]} -gt 0 ]; then
    $P "${train[@]}" --side-by-side $(printf -- '--stage %s ' "${later[@]}")
    keep "${later[@]}"
  fi
  ;;
keep)
  keep_run $OUT $KEEP $STAGES
  ;;
eval)
  data=$(scored_set "$2" heldout-cities heldout val test)
  w() { echo "$1=$OUT/$1.safetensors"; }
  $P eval $data --model "$(w marginal)" --model "$(w joint)" --model "$(w joint-no-candidates)" \
    --model kinematic --model "marginal-pool=$OUT/marginal.safetensors:marginal-pool" \
    --model previous=$PREVIOUS/joint.safetensors \
    --ci joint-marginal --ci joint-marginal-pool --ci joint-joint-no-candidates \
    --ci joint-kinematic --ci joint-constant_velocity --ci marginal-pool-marginal \
    --ci joint-previous --by-network "${@:3}"
  $P diagnose $data --by-network --model "$(w joint)" --model "ablation=$OUT/joint-no-candidates.safetensors" \
    --model "$(w marginal)" --model previous=$PREVIOUS/joint.safetensors
  ;;
choose)
  data=$(scored_set "$2" heldout-cities heldout-signals heldout val)
  models=(--model shipped=weights/joint.safetensors --model $RUN=$OUT/joint.safetensors)
  $P eval $data "${models[@]}" --model kinematic --ci $RUN-shipped --by-network
  $P diagnose $data "${models[@]}" --by-network
  ;;
ship)
  from=${2:-$OUT}
  # All four stages or none: a partial copy would ship a mix of two runs.
  for stage in $STAGES; do
    for f in $(stage_files "$from" $stage); do
      test -e "$f" || { echo "$f is missing: $from is not a finished run" >&2; exit 1; }
    done
  done
  [ "$(realpath "$from")" = "$(realpath weights)" ] || copy_stages "$from" weights $STAGES
  shard=data/test/sumo-berlin-test-200.shard
  $P eval --data $shard --model marginal=weights/marginal.safetensors \
    --model joint=weights/joint.safetensors --json > weights/shipped-metrics.json
  tmp=$(mktemp -d)
  for mode in marginal joint; do
    $P predict $shard --model weights/$mode.safetensors --out $tmp/$mode.jsonl
  done
  for i in 0 1 2 3 4; do
    $P render $shard --index $i -o docs/img/predictions-$i.png --scale 1 \
      --predictions "Marginal=$tmp/marginal.jsonl" --predictions "ProspectNet (joint)=$tmp/joint.jsonl"
  done
  rm -r "$tmp"
  ;;
*)
  sed -n '2,30p' "$0" >&2
  exit 2
  ;;
esac
