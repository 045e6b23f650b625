#!/usr/bin/env python3
"""Golden values for the WOMD interactive motion metrics, from the official op.

Builds edge-case groups (invalid ground truth at measurement steps, score ties and
zero scores, all-miss groups, every trajectory type, speeds below/inside/above the
speed-scaling band, overlaps through rotated boxes, pedestrians and cyclists in a
group), runs `waymo_open_dataset`'s `motion_metrics` op on each group alone and on the
whole batch, and writes inputs and outputs to
`crates/core/tests/golden/womd_interactive_golden.json.gz`.

Run outside CI (it needs TensorFlow):

    python3 -m venv /tmp/wod
    /tmp/wod/bin/pip install tensorflow-cpu==2.13.0
    /tmp/wod/bin/pip install --no-deps waymo-open-dataset-tf-2-12-0==1.6.7
    /tmp/wod/bin/python tools/womd-golden/make_golden.py

The Rust test `tests/womd_golden.rs` recomputes every number without TensorFlow.
"""

import gzip
import json
import math
import os
import sys

import numpy as np
import tensorflow as tf
from google.protobuf import text_format
from waymo_open_dataset.metrics.ops import py_metrics_ops
from waymo_open_dataset.metrics.python import config_util_py as config_util
from waymo_open_dataset.protos import motion_metrics_pb2

CONFIG_TEXT = """
track_steps_per_second: 10
prediction_steps_per_second: 2
track_history_samples: 10
track_future_samples: 80
speed_lower_bound: 1.4
speed_upper_bound: 11.0
speed_scale_lower: 0.5
speed_scale_upper: 1.0
step_configurations { measurement_step: 5 lateral_miss_threshold: 1.0 longitudinal_miss_threshold: 2.0 }
step_configurations { measurement_step: 9 lateral_miss_threshold: 1.8 longitudinal_miss_threshold: 3.6 }
step_configurations { measurement_step: 15 lateral_miss_threshold: 3.0 longitudinal_miss_threshold: 6.0 }
max_predictions: 6
"""

STEPS = 91
CURRENT = 10
PRED_STEPS = 16
MODES = 6
VEHICLE, PEDESTRIAN, CYCLIST = 1, 2, 3
SIZES = {VEHICLE: (4.6, 1.9), PEDESTRIAN: (0.7, 0.7), CYCLIST: (1.8, 0.7)}


def f32(v):
    return np.float32(v)


def track(rng, start, heading, speed, yaw_rate, accel=0.0, kind=VEHICLE):
    """A kinematic track [91, 7]: x, y, length, width, heading, vx, vy."""
    length, width = SIZES[kind]
    out = np.zeros((STEPS, 7), np.float64)
    x, y, h, v = start[0], start[1], heading, speed
    # Integrate backwards for the history so that step 10 is `start`.
    states = {}
    for direction, rng_steps in ((1, range(CURRENT, STEPS)), (-1, range(CURRENT, -1, -1))):
        x, y, h, v = start[0], start[1], heading, speed
        for k in rng_steps:
            states[k] = (x, y, h, v)
            dt = 0.1 * direction
            v_next = max(0.0, v + accel * dt) if direction > 0 else max(0.0, v - accel * 0.1)
            h += yaw_rate * dt
            x += v * math.cos(h) * dt
            y += v * math.sin(h) * dt
            v = v_next
    for k in range(STEPS):
        x, y, h, v = states[k]
        out[k] = (x, y, length, width, h, v * math.cos(h), v * math.sin(h))
    return np.round(out, 3)


def predictions(rng, gt_agents, case):
    """[6, 2, 16, 2] joint trajectories and [6] scores."""
    idx = np.array([CURRENT + 5 * (t + 1) for t in range(PRED_STEPS)])
    traj = np.zeros((MODES, len(gt_agents), PRED_STEPS, 2))
    for m in range(MODES):
        for a, g in enumerate(gt_agents):
            base = g[idx, :2].copy()
            if case == "all_miss":
                offset = np.array([15.0 + 3 * m, -12.0])
            elif m == 0 and case != "best_last":
                offset = rng.normal(0, 0.3, 2)
            else:
                offset = rng.normal(0, 1.5 + 2.0 * m, 2)
            drift = np.linspace(0, 1, PRED_STEPS)[:, None] * rng.normal(0, 0.5 * m + 0.2, 2)
            traj[m, a] = base + offset + drift
    if case == "best_last":
        traj = traj[::-1].copy()
    scores = rng.uniform(0.01, 1.0, MODES)
    if case == "ties":
        scores[:] = 0.5
    elif case == "pair_ties":
        scores[1] = scores[0]
        scores[3] = scores[2]
    elif case == "zero_scores":
        scores[:] = 0.0
    elif case == "probabilities":
        scores = scores / scores.sum()
    return np.round(traj, 3), np.round(scores, 4)


def make_group(rng, i):
    cases = ["plain", "ties", "pair_ties", "zero_scores", "all_miss", "best_last", "probabilities"]
    case = cases[i % len(cases)]
    kinds = [VEHICLE, VEHICLE]
    if i % 9 == 4:
        kinds[1] = PEDESTRIAN
    if i % 11 == 6:
        kinds[0] = CYCLIST
    if i % 23 == 10:
        kinds = [PEDESTRIAN, CYCLIST]
    # Speeds below, inside and above the scaling band; every turn type.
    speed_choices = [0.3, 0.9, 1.3, 2.5, 6.0, 9.7, 12.0, 16.0]
    yaw_choices = [0.0, 0.0, 0.02, -0.02, 0.12, -0.12, 0.25, -0.25, 0.45, -0.45, 0.0]
    agents = []
    for a, kind in enumerate(kinds):
        speed = speed_choices[(i + 3 * a) % len(speed_choices)] * (0.3 if kind == PEDESTRIAN else 1.0)
        yaw = yaw_choices[(i * 7 + a) % len(yaw_choices)]
        accel = [0.0, -0.8, 0.6][(i + a) % 3]
        start = rng.uniform(-60, 60, 2)
        agents.append(track(rng, start, rng.uniform(-math.pi, math.pi), speed, yaw, accel, kind))
    others = []
    n_other = i % 4
    for o in range(n_other):
        kind = [VEHICLE, PEDESTRIAN, CYCLIST][o % 3]
        if i % 5 == 0:
            # Park an object on agent 0's path: an overlap through a rotated box.
            k = 30 + 10 * o
            start = agents[0][k, :2] + rng.normal(0, 0.8, 2)
            others.append(track(rng, start, rng.uniform(-math.pi, math.pi), 0.0, 0.0, 0.0, kind))
        else:
            start = rng.uniform(-80, 80, 2)
            others.append(track(rng, start, rng.uniform(-math.pi, math.pi), rng.uniform(0, 8), 0.0, 0.0, kind))
    gt = np.stack(agents + others)
    valid = np.ones(gt.shape[:2], bool)
    # Invalid ground truth at measurement steps and elsewhere.
    if i % 6 == 1:
        valid[1, CURRENT + 5 * 6] = False  # 3 s
    if i % 8 == 3:
        valid[0, CURRENT + 5 * 10] = False  # 5 s
    if i % 10 == 7:
        valid[0, CURRENT + 5 * 16] = False  # 8 s
    if i % 13 == 5:
        valid[1, 60:] = False  # a track that ends early
    if i % 17 == 8:
        valid[0, CURRENT] = False  # unclassifiable
    if i % 19 == 9:
        valid[1, CURRENT + 1:] = False  # no future at all
    if i % 7 == 2 and len(others) > 0:
        valid[len(agents), CURRENT] = False  # another object not there now
    kinds_all = kinds + [[VEHICLE, PEDESTRIAN, CYCLIST][o % 3] for o in range(n_other)]
    traj, scores = predictions(rng, agents, case)
    return {
        "case": case,
        "gt": gt,
        "valid": valid,
        "object_type": np.array(kinds_all),
        "trajectories": traj,
        "scores": scores,
    }


def run_op(groups, config):
    b = len(groups)
    a_max = max(g["gt"].shape[0] for g in groups)
    gt = np.zeros((b, a_max, STEPS, 7), np.float32)
    valid = np.zeros((b, a_max, STEPS), bool)
    types = np.zeros((b, a_max), np.int64)
    traj = np.zeros((b, 1, MODES, 2, PRED_STEPS, 2), np.float32)
    scores = np.zeros((b, 1, MODES), np.float32)
    for i, g in enumerate(groups):
        n = g["gt"].shape[0]
        gt[i, :n] = g["gt"]
        valid[i, :n] = g["valid"]
        types[i, :n] = g["object_type"]
        traj[i, 0] = g["trajectories"]
        scores[i, 0] = g["scores"]
    indices = np.tile(np.array([[[0, 1]]], np.int64), (b, 1, 1))
    mask = np.ones((b, 1, 2), bool)
    out = py_metrics_ops.motion_metrics(
        prediction_trajectory=tf.constant(traj),
        prediction_score=tf.constant(scores),
        ground_truth_trajectory=tf.constant(gt),
        ground_truth_is_valid=tf.constant(valid),
        prediction_ground_truth_indices=tf.constant(indices),
        prediction_ground_truth_indices_mask=tf.constant(mask),
        object_type=tf.constant(types),
        config=config.SerializeToString(),
    )
    names = ["min_ade", "min_fde", "miss_rate", "overlap_rate", "map"]
    return {name: [float(v) for v in t.numpy()] for name, t in zip(names, out[:5])}


def number(v):
    return float(np.format_float_positional(np.float32(v), unique=True, trim="-"))


def main():
    config = motion_metrics_pb2.MotionMetricsConfig()
    text_format.Parse(CONFIG_TEXT, config)
    rng = np.random.default_rng(20261213)
    groups = [make_group(rng, i) for i in range(int(os.environ.get("GOLDEN_GROUPS", "240")))]
    per_group = [run_op([g], config) for g in groups]
    batch = run_op(groups, config)
    out = {
        "generator": "tools/womd-golden/make_golden.py with waymo-open-dataset-tf-2-12-0==1.6.7",
        "breakdowns": config_util.get_breakdown_names_from_motion_config(config),
        "batch": batch,
        "groups": [
            {
                "case": g["case"],
                "gt": [[[number(v) for v in s] for s in t] for t in g["gt"]],
                "valid": g["valid"].tolist(),
                "object_type": g["object_type"].tolist(),
                "trajectories": [[[[number(v) for v in p] for p in a] for a in m] for m in g["trajectories"]],
                "scores": [number(v) for v in g["scores"]],
                "expected": r,
            }
            for g, r in zip(groups, per_group)
        ],
    }
    path = os.path.join(os.path.dirname(__file__), "../../crates/core/tests/golden/womd_interactive_golden.json.gz")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with gzip.open(path, "wt") as f:
        json.dump(out, f, separators=(",", ":"))
    print(f"wrote {len(groups)} groups to {os.path.normpath(path)}", file=sys.stderr)


if __name__ == "__main__":
    main()
