# Sourced by the run scripts (tools/places-run.sh, tools/signals-arms.sh, tools/cities-arms.sh,
# tools/confidence-arms.sh, tools/penalty-arms.sh): the datasets they train on and the
# sets they score on.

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
