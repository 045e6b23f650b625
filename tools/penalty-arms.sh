#!/bin/bash
# The overlap penalty of the pair target, arm against arm (docs/training.md, "The
# overlap penalty, trained"): joint stages of STEPS steps from the marginal stage
# shipped then (experiments/polylines128/marginal-stage1.safetensors, 128 polylines),
# each with its own `--pair-overlap-penalty`, on the first 10,000 training pairs,
# seed 0, the arms side by side in one process each; then the validation split and the held-out places
# score them beside each other (`eval` and `diagnose`). The test split is not used.
#
#   tools/penalty-arms.sh train [STEPS]   (default 1500) into runs/penalty/<penalty>
#   tools/penalty-arms.sh eval heldout|val
set -e
cd "$(dirname "$0")/.."
ARMS="0 2.3 4.6"
OUT=runs/penalty
cargo build --release --package prospect-cli
P=${CARGO_TARGET_DIR:-target}/release/prospect
source tools/scored-sets.sh
case "$1" in
train)
  steps=${2:-1500}
  pids=()
  for arm in $ARMS; do
    mkdir -p $OUT/$arm
    cp -n experiments/polylines128/marginal-stage1.safetensors $OUT/$arm/
    $P train --data datasets/sumo --out $OUT/$arm --stage joint --joint-steps "$steps" \
      --eval-every 500 --seed 0 --train-limit 10000 --pair-overlap-penalty $arm \
      > $OUT/$arm/train.log 2>&1 &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do wait $pid; done
  ;;
eval)
  data=$(scored_set "$2" heldout val)
  # The arms by name: no penalty, ln 10 and ln 100 nats.
  models=(--model none=$OUT/0/joint.safetensors --model ln10=$OUT/2.3/joint.safetensors
    --model ln100=$OUT/4.6/joint.safetensors)
  cis=(--ci ln10-none --ci ln100-none)
  $P eval $data "${models[@]}" "${cis[@]}"
  $P diagnose $data "${models[@]}"
  ;;
*)
  sed -n '2,10p' "$0" >&2
  exit 2
  ;;
esac
