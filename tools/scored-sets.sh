# Sourced by the run scripts (tools/places-run.sh, tools/signals-arms.sh, tools/cities-arms.sh,
# tools/confidence-arms.sh, tools/penalty-arms.sh, tools/score-lanes-arms.sh,
# tools/route-time-arms.sh, tools/right-of-way-arms.sh, tools/pair-rule-arms.sh,
# tools/turnaround-arms.sh): the
# datasets they train on, the
# sets they score on, and
# arms trained side by side.

# dataset PLAN DIR: builds datasets/DIR with `--plan PLAN` unless it is there.
dataset() {
  test -f datasets/$2/manifest.json || cargo xtask dataset --plan $1
}

# scored_set SET ALLOWED…: the --data and --split that score on SET, which has to be one
# of ALLOWED (a held-out set's dataset is built first if missing).
scored_set() {
  local set=$1
  shift
  case " $* " in
  *" $set "*) ;;
  *) echo "$(basename "$0"): the set is one of $(echo $* | tr ' ' '|'), not '$set'" >&2; return 2 ;;
  esac
  case $set in
  heldout | heldout-signals | heldout-cities) dataset $set $set >&2; echo "--data datasets/$set --split val" ;;
  val) echo "--data datasets/sumo --split val" ;;
  test) echo "--data datasets/sumo --split test" ;;
  *) echo "$(basename "$0"): no dataset scores on '$set'" >&2; return 2 ;;
  esac
}

# train_arms OUT WEIGHTS ARM…: trains every ARM whose OUT/ARM/WEIGHTS is missing side
# by side, a process each, by the caller's `train_arm ARM` (its output in
# OUT/ARM/train.log), and waits for them all.
train_arms() {
  local out=$1 weights=$2 arm pids=()
  shift 2
  for arm in "$@"; do
    mkdir -p "$out/$arm"
    test -e "$out/$arm/$weights" && continue
    train_arm "$arm" > "$out/$arm/train.log" 2>&1 &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid"; done
}

# arm_models OUT WEIGHTS ARM…: the `--model ARM=OUT/ARM/WEIGHTS` of each ARM.
arm_models() {
  local out=$1 weights=$2 arm
  shift 2
  for arm in "$@"; do
    echo "--model $arm=$out/$arm/$weights"
  done
}
