#!/bin/bash
# Training speed: burn-flex scalar on one thread (the build before e0b81ea) against
# burn-flex with SIMD on one thread and with SIMD and rayon on both cores.
# The same data, seed and steps; the stage time is the history's `seconds` (no loading).
# The old build: git worktree add /tmp/old bda71e0 && (cd /tmp/old &&
#   CARGO_TARGET_DIR=/tmp/oldtarget cargo build --release -p prospect-cli);
# the new one: cargo build --release -p prospect-cli && cp target/release/prospect runs/places/.
# The data: cargo xtask dataset (its part .parts/shipped-ingolstadt-s1).
cd "$(dirname "$0")/.."
D=datasets/sumo/.parts/shipped-ingolstadt-s1
args="--data $D --train-limit 2000 --marginal-steps 200 --joint-steps 100 --eval-every 1000 --no-ablation"
run() { # name binary threads
  rm -rf runs/train-speed/$1; mkdir -p runs/train-speed/$1
  for stage in marginal-stage1 joint; do
    RAYON_NUM_THREADS=$3 /usr/bin/time -f "$1 $stage: %e s wall, %U s user, %M KB" $2 train $args --out runs/train-speed/$1 --stage $stage > runs/train-speed/$1/$stage.log 2>&1
    tail -1 runs/train-speed/$1/$stage.log
  done
  python3 - "$1" <<'PY'
import json,sys
n=sys.argv[1]
for s in ["marginal-stage1","joint"]:
    h=json.load(open(f"runs/train-speed/{n}/{s}.history.json"))
    l=h["losses"]
    print(f"{n} {s}: {h['seconds']:.1f} s for {h['step']} steps = {h['seconds']/h['step']:.3f} s/step; loss step 0 {l[0]['total']:.6f}, last {l[-1]['total']:.6f}")
PY
}
run scalar-1 /tmp/oldtarget/release/prospect 1
run simd-1 runs/places/prospect 1
run simd-rayon-2 runs/places/prospect 2
# The burn forward (docs/perf.md's rows), the same three builds.
for b in 1 16; do for mode in joint marginal; do
  for v in "scalar-1 /tmp/oldtarget/release/prospect 1" "simd-1 runs/places/prospect 1" "simd-rayon-2 runs/places/prospect 2"; do
    set -- $v
    echo "$1 burn forward $mode batch $b: $(RAYON_NUM_THREADS=$3 $2 bench forward --backend burn --count 64 --repeat 10 --batch $b --mode $mode 2>&1 | tail -1)"
  done
done; done
