#!/usr/bin/env python3
"""How many agents turn around within their 8 s, and what that costs a model
(docs/training.md, "The agents that turn around").

An agent turns around when the direction it moves in over its last second (steps 80 →
90) lies more than 2.5 rad (143°) off its heading now: SUMO drives a turnaround
connection (`dir="t"`) where a route needs one. netgenerate's networks are built
`--no-turnarounds` (docs/data.md); the real networks keep theirs.

Per input and network it prints the agents (valid at steps 80 and 90) and the share
that turn around; with `--model NAME=WEIGHTS`, per class of agent (stays slow: under
1 m over the last second; straight on; turns: more than 30° off; turns around) the
agents, the best of the K joint pairs' endpoint error at 8 s (median and mean), the
class's share of the summed error, and how often one of the agent's N marginal
candidates, or one of its K trajectories, turns around too.

    tools/turnarounds.py [--model joint=weights/joint.safetensors] DATASET|SHARD…

A dataset directory is read at its val split (the held-out sets have no other); a
shard is read whole.
"""
import argparse
import collections
import glob
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile

TURNED_AROUND_RAD = 2.5
TURNS_RAD = math.pi / 6
SLOW_M = 1.0
CLASSES = ("slow", "straight on", "turns", "turns around")


def wrap(angle):
    return (angle + math.pi) % (2 * math.pi) - math.pi


def last_second(points):
    """The direction of the last second of a trajectory (80 or more points, the last
    one at 8 s), or None where it moves under `SLOW_M`."""
    a, b = points[-11], points[-1]
    return None if math.dist(a, b) < SLOW_M else math.atan2(b[1] - a[1], b[0] - a[0])


def turns_around(points, heading):
    direction = last_second(points)
    return direction is not None and abs(wrap(direction - heading)) > TURNED_AROUND_RAD


def classify(track):
    points = [(track["x"][k], track["y"][k]) for k in range(80, 91)]
    direction = last_second(points)
    if direction is None:
        return "slow"
    off = abs(wrap(direction - track["heading"][10]))
    return "turns around" if off > TURNED_AROUND_RAD else "turns" if off > TURNS_RAD else "straight on"


def shards_of(path):
    return sorted(glob.glob(os.path.join(path, "val", "*.shard"))) if os.path.isdir(path) else [path]


def scenarios(prospect, shard, scratch):
    out = os.path.join(scratch, os.path.basename(shard).removesuffix(".shard"))
    subprocess.run([prospect, "convert", shard, out], check=True, stdout=subprocess.DEVNULL)
    for path in sorted(glob.glob(os.path.join(out, "*.json"))):
        with open(path, encoding="utf-8") as f:
            yield json.load(f)


def predictions(prospect, shard, weights, out):
    subprocess.run(
        [prospect, "predict", shard, "--model", weights, "--candidates", "--out", out],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    with open(out, encoding="utf-8") as f:
        return {r["scenario_id"]: r for r in map(json.loads, f)}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("inputs", nargs="+")
    parser.add_argument("--model", action="append", default=[], metavar="NAME=WEIGHTS")
    args = parser.parse_args()
    models = [tuple(m.split("=", 1)) for m in args.model]
    if any(len(m) != 2 for m in models):
        sys.exit("--model takes NAME=WEIGHTS")
    prospect = os.path.join(os.path.dirname(__file__), "..", "target", "release", "prospect")
    shares, costs = [], []
    for path in args.inputs:
        name = os.path.basename(os.path.normpath(path)).removesuffix(".shard")
        agents = collections.Counter()  # network -> agents
        around = collections.Counter()  # network -> agents that turn around
        # (model, class) -> [errors], [candidates turn around], [K pairs turn around]
        errors = collections.defaultdict(list)
        covered = collections.defaultdict(lambda: [0, 0])
        with tempfile.TemporaryDirectory() as scratch:
            for shard in shards_of(path):
                predicted = {
                    model: predictions(prospect, shard, weights, os.path.join(scratch, f"{model}.jsonl"))
                    for model, weights in models
                }
                for s in scenarios(prospect, shard, scratch):
                    tracks = {t["id"]: t for t in s["tracks"]}
                    for slot, agent in enumerate(s["interactive_pair"]):
                        track = tracks[agent]
                        if not (track["valid"][80] and track["valid"][90]):
                            continue
                        kind = classify(track)
                        network = s["source"]["network"]
                        agents[network] += 1
                        around[network] += kind == "turns around"
                        end = (track["x"][90], track["y"][90])
                        heading = track["heading"][10]
                        for model, by_id in predicted.items():
                            record = by_id[s["scenario_id"]]
                            errors[(model, kind)].append(
                                min(math.dist(p["trajectories"][slot][-1], end) for p in record["pairs"])
                            )
                            if kind == "turns around":
                                cover = covered[model]
                                cover[0] += any(turns_around(t, heading) for t in record["candidates"][slot]["trajectories"])
                                cover[1] += any(turns_around(p["trajectories"][slot], heading) for p in record["pairs"])
        total, turned = sum(agents.values()), sum(around.values())
        by_network = ", ".join(f"{n} {100 * around[n] / agents[n]:.1f} % of {agents[n]}" for n in sorted(agents))
        shares.append(f"| {name} | {total} | {100 * turned / max(total, 1):.1f} % | {by_network} |")
        for model, _ in models:
            summed = sum(sum(errors[(model, kind)]) for kind in CLASSES) or 1.0
            for kind in CLASSES:
                e = errors[(model, kind)]
                if not e:
                    continue
                cover = ""
                if kind == "turns around":
                    n = len(e)
                    cover = f"{100 * covered[model][0] / n:.1f} % / {100 * covered[model][1] / n:.1f} %"
                costs.append(
                    f"| {name} | {model} | {kind} | {len(e)} | {statistics.median(e):.2f} / {statistics.mean(e):.2f} m | "
                    f"{100 * sum(e) / summed:.1f} % | {cover} |"
                )
    print("| input | agents | turn around | by network |")
    print("|---|---|---|---|")
    print("\n".join(shares))
    if costs:
        print()
        print("| input | model | agents that | agents | best of K at 8 s: median / mean | share of the summed error | "
              "turning around among its N candidates / K trajectories |")
        print("|---|---|---|---|---|---|---|")
        print("\n".join(costs))


if __name__ == "__main__":
    main()
