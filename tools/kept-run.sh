# Sourced by the run scripts (tools/places-run.sh, tools/signals-arms.sh): a run trains
# into runs/NAME, which git ignores, and keeps what has to outlive the machine in
# experiments/NAME, which it tracks — each finished stage's weights, history and curve,
# and the checkpoint of a stage cut off — so that a run goes on from a fresh clone.

# stage_files DIR STAGE: the files of a finished stage.
stage_files() {
  echo "$1/$2.safetensors $1/$2.history.json $1/$2.curve.svg"
}

# copy_stages FROM TO STAGE…
copy_stages() {
  local from=$1 to=$2 stage
  shift 2
  for stage in "$@"; do
    cp $(stage_files "$from" $stage) "$to/"
  done
}

# restore_run OUT KEEP: what KEEP holds, into OUT; a checkpoint only where OUT has none
# of its own (this machine's is the newer).
restore_run() {
  local out=$1 keep=$2 f dir
  mkdir -p "$out" "$keep"
  for f in "$keep"/*.safetensors "$keep"/*.history.json "$keep"/*.curve.svg; do
    if [ -e "$f" ]; then cp -n "$f" "$out/"; fi
  done
  for dir in "$keep"/checkpoints/*/; do
    if [ -d "$dir" ] && ! [ -d "$out/checkpoints/$(basename "$dir")" ]; then
      mkdir -p "$out/checkpoints" && cp -r "$dir" "$out/checkpoints/"
    fi
  done
}

# keep_stages OUT KEEP STAGE…: finished stages into KEEP, their kept checkpoints dropped.
keep_stages() {
  local out=$1 keep=$2 stage
  shift 2
  copy_stages "$out" "$keep" "$@"
  for stage in "$@"; do rm -rf "$keep/checkpoints/$stage"; done
}

# keep_run OUT KEEP STAGE…: every finished one of the stages, and the checkpoint of
# every other one that has begun.
keep_run() {
  local out=$1 keep=$2 stage step
  shift 2
  mkdir -p "$keep"
  for stage in "$@"; do
    if [ -e "$out/$stage.safetensors" ]; then
      keep_stages "$out" "$keep" $stage
      echo "kept $stage, finished"
    elif [ -d "$out/checkpoints/$stage" ]; then
      mkdir -p "$keep/checkpoints" && rm -rf "$keep/checkpoints/$stage"
      cp -r "$out/checkpoints/$stage" "$keep/checkpoints/"
      step=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["step"])' \
        "$out/checkpoints/$stage/history.json")
      echo "kept $stage's checkpoint at step $step"
    fi
  done
}
