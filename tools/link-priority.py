#!/usr/bin/env python3
"""Whether the right of way the scenario format drops tells who of a pair goes first,
and whether a model's predictions follow it (docs/training.md, "Who goes first through
a turn").

SUMO gives each link of a junction a state — at a light `G` (green, has way) or `g`
(green, must yield: a permitted turn across oncoming traffic), both WOMD's `go` in our
scenarios; without a light `M` (has way) or `m`, `=`, `s`, `w`, `%` (yields) — and
each junction a `response` matrix: which of its links each link must yield to. For
each mined pair this finds where the two futures meet (their nearest approach, within
2 m, as `turn_cues::Order`: the one there at the earlier step goes first), the
junction both drive through nearest that place (of the internal lanes whose points
lie within 1.5 m of a path on average and 2.5 m each), each agent's link there (the
junction's lane its path follows best), the links' states at the current step (step
10; the scenario's own signal state of the lane is checked against it, and so is its
`yields_to` where it has one) and whether one link yields to the other.

It prints, per set:
- per movement (left, straight, right) and the link's state, the agents and the share
  that go first;
- the pairs whose paths meet at a junction both drive through, and over those with
  both links green (or no light) how often the one with way goes first: by the links'
  states, by the junction's `response`, and by the response where both go straight on
  or both turn (the movement does not tell them apart), beside how often the one going
  straight goes first where one turns and the other does not;
- with `--model NAME=WEIGHTS`, per class of those pairs by the junction's rule, how
  often the model's top pair has the truth's order (the one of its two trajectories
  that comes nearest the place where the truth's paths meet at the earlier step goes
  first) and the share of its K pairs' scores on pairs in that order.

    tools/link-priority.py [--split val] [--model joint=weights/joint.safetensors …] DATASET…

Reads one split's shards (default val: the held-out sets have no other; the test split
is left alone unless named). Needs target/release/prospect (`cargo build --release -p
prospect-cli`) and the SUMO files of the dataset's build (`DATASET/.work`).
"""
import argparse
import bisect
import collections
import glob
import gzip
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

CURRENT_STEP = 10
LAST_STEP = 90
STEP_S = 0.1
ON_PATH_M = 1.5
ALONG_PATH_M = 2.5
MEET_M = 2.0
DIRECTIONS = {"s": "straight", "l": "left", "r": "right"}


def network_file(work):
    local = glob.glob(os.path.join(work, "*.net.xml"))
    if local:
        return local[0]
    with open(os.path.join(work, "tls-switches.xml"), encoding="utf-8") as f:
        found = re.search(r'<net-file value="([^"]+)"', f.read(4096))
    return found.group(1) if found else None


class Network:
    """A SUMO network's internal lanes by their ends (world metres), each with its
    connection's direction, light and link index, and state."""

    def __init__(self, path):
        with (gzip.open if path.endswith(".gz") else open)(path, "rb") as f:
            root = ET.parse(f).getroot()
        location = root.find("location")
        ox, oy = (float(v) for v in location.get("netOffset", "0,0").split(","))
        self.by_ends = {}
        shapes = {}
        for edge in root.iter("edge"):
            if edge.get("function") != "internal":
                continue
            for lane in edge.iter("lane"):
                points = [tuple(float(v) for v in p.split(",")[:2]) for p in lane.get("shape").split()]
                shapes[lane.get("id")] = [(x - ox, y - oy) for x, y in points]
        # Each junction's internal lanes in link order, and which links each link must
        # yield to: SUMO's `response`, one bit per link, link 0 rightmost.
        junction_of, responses = {}, {}
        for j in root.iter("junction"):
            # An internal junction (where a turn waits) lists the lanes it waits for.
            if j.get("type") == "internal":
                continue
            for index, lane in enumerate(j.get("intLanes", "").split()):
                junction_of[lane] = (j.get("id"), index)
            responses[j.get("id")] = {int(r.get("index")): r.get("response") for r in j.iter("request")}
        self.responses = responses
        # A link that waits inside the junction (`cont`) goes on along a second internal
        # lane, and the junction lists that one.
        continues = {}
        for c in root.iter("connection"):
            if c.get("from", "").startswith(":") and c.get("via"):
                continues[f"{c.get('from')}_{c.get('fromLane')}"] = c.get("via")
        for c in root.iter("connection"):
            via = c.get("via")
            if via is None or c.get("from", "").startswith(":") or via not in shapes:
                continue
            junction, index = junction_of.get(via) or junction_of.get(continues.get(via), (None, None))
            link = {
                "dir": c.get("dir", "").lower(),
                "tl": c.get("tl"),
                "tl_index": int(c.get("linkIndex")) if c.get("tl") else None,
                "state": c.get("state"),
                "junction": junction,
                "index": index,
            }
            self.by_ends[ends(shapes[via])] = link

    def link(self, points):
        return self.by_ends.get(ends(points))

    def yields(self, link, foe):
        """Whether `link` must yield to `foe`, a link of the same junction."""
        response = self.responses.get(link["junction"], {}).get(link["index"], "")
        return 0 <= len(response) - 1 - foe["index"] < len(response) and response[-1 - foe["index"]] == "1"


def ends(points):
    (x0, y0), (x1, y1) = points[0], points[-1]
    return (round(x0, 1), round(y0, 1), round(x1, 1), round(y1, 1))


class Lights:
    """Each light's switches, `(time, state)` in time order."""

    def __init__(self, path):
        self.switches = collections.defaultdict(list)
        if not os.path.exists(path):
            return
        for _, e in ET.iterparse(path):
            if e.tag == "tlsState":
                self.switches[e.get("id")].append((float(e.get("time")), e.get("state")))
            e.clear()
        self.times = {tl: [t for t, _ in s] for tl, s in self.switches.items()}

    def state(self, tl, index, time):
        k = bisect.bisect_right(self.times.get(tl, []), time + 1e-6) - 1
        if k < 0:
            return None
        return self.switches[tl][k][1][index]


def future(track):
    return [
        (k, (track["x"][k], track["y"][k]))
        for k in range(CURRENT_STEP + 1, len(track["valid"]))
        if track["valid"][k]
    ]


def distance_to_path(p, path):
    """The distance of point `p` to the polyline `path`, metres."""
    best = math.inf
    for (ax, ay), (bx, by) in zip(path, path[1:]):
        dx, dy = bx - ax, by - ay
        length2 = dx * dx + dy * dy
        t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / length2))
        best = min(best, math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy))
    return best


def driven_links(scenario, network, path):
    """Every internal lane that is a connection's first and that the path drives along
    (its points within `ON_PATH_M` of the path on average and `ALONG_PATH_M` each, so
    a short turnaround beside a straight path is not taken for it): `(lane id, link,
    points, mean distance)`."""
    if len(path) < 2:
        return []
    xs, ys = [p[0] for p in path], [p[1] for p in path]
    low, high = (min(xs) - ON_PATH_M, min(ys) - ON_PATH_M), (max(xs) + ON_PATH_M, max(ys) + ON_PATH_M)
    driven = []
    for lane in scenario["map"]["lanes"]:
        if not lane["is_junction"] or len(lane["points"]) < 2:
            continue
        link = network.link(lane["points"])
        if link is None:
            continue
        points = lane["points"]
        if not any(low[0] <= x <= high[0] and low[1] <= y <= high[1] for x, y in points):
            continue
        off = [distance_to_path(p, path) for p in points]
        if sum(off) / len(off) <= ON_PATH_M and max(off) <= ALONG_PATH_M:
            driven.append((lane["id"], link, points, sum(off) / len(off)))
    return driven


def meeting(own, other):
    """The nearest approach of two futures, `(own step, other step, own position)`, if
    within `MEET_M`."""
    nearest = None
    for i, p in own:
        for j, q in other:
            d = math.dist(p, q)
            if nearest is None or d < nearest[0]:
                nearest = (d, i, j, p)
    if nearest is None or nearest[0] > MEET_M:
        return None
    return nearest[1:]


def priority(link, lights, time):
    """("light", has way) or ("none", has way); None where the light is not green."""
    if link["tl"] is not None:
        c = lights.state(link["tl"], link["tl_index"], time)
        if c not in ("G", "g"):
            return None
        return ("light", c == "G")
    return ("no light", link["state"] == "M")


def predicted_pairs(prospect, shard, weights, out):
    """`scenario id -> [(score, agent A's trajectory, agent B's)]` of a model's K pairs."""
    subprocess.run([prospect, "predict", shard, "--model", weights, "--out", out], check=True, stdout=subprocess.DEVNULL)
    pairs = {}
    with open(out, encoding="utf-8") as f:
        for line in f:
            record = json.loads(line)
            pairs[record["scenario_id"]] = [(p["score"], *p["trajectories"]) for p in record["pairs"]]
    return pairs


def first_there(trajectories, where):
    """Whether the first trajectory comes nearest `where` no later than the second."""
    step = [min(range(len(t)), key=lambda k: math.dist(t[k], where)) for t in trajectories]
    return step[0] <= step[1]


def measure(dataset, split, prospect, scratch, models):
    agents = collections.Counter()  # (kind, dir, has way, order) -> agents
    pairs = collections.Counter()  # (by state or response, kind, the one with way goes first) -> pairs
    straight_first = collections.Counter()  # the one going straight goes first -> pairs
    counts = collections.Counter()  # where the pairs' paths meet -> pairs
    # (model, class of pair) -> [pairs, top pair in the truth's order, score on pairs in
    # it, joint FDE at 8 s summed, pairs with both at 8 s]
    model_order = collections.defaultdict(lambda: [0, 0, 0.0, 0.0, 0])
    disagree = 0
    for work in sorted(glob.glob(os.path.join(dataset, ".work", "*"))):
        net = network_file(work)
        shards = sorted(glob.glob(os.path.join(dataset, split, os.path.basename(work) + "-*.shard")))
        if net is None or not shards:
            continue
        network = Network(net)
        lights = Lights(os.path.join(work, "tls-switches.xml"))
        for shard in shards:
            # A directory: an output named `.shard` would be a shard again.
            out = os.path.join(scratch, os.path.basename(shard).removesuffix(".shard"))
            subprocess.run([prospect, "convert", shard, out], check=True, stdout=subprocess.DEVNULL)
            predicted = {
                name: predicted_pairs(prospect, shard, weights, f"{out}-{name}.jsonl") for name, weights in models
            }
            for path in sorted(glob.glob(os.path.join(out, "*.json"))):
                with open(path, encoding="utf-8") as f:
                    s = json.load(f)
                tracks = {t["id"]: t for t in s["tracks"]}
                time = s["source"]["window_s"][0] + CURRENT_STEP * STEP_S
                futures = [future(tracks[a]) for a in s["interactive_pair"]]
                met = meeting(*futures)
                if met is None:
                    counts["apart"] += 1
                    continue
                i, j, where = met
                driven = [driven_links(s, network, [p for _, p in f]) for f in futures]
                # The junction both drive through nearest where they meet: where their
                # order is decided.
                shared = {e[1]["junction"] for e in driven[0]} & {e[1]["junction"] for e in driven[1]} - {None}
                if not shared:
                    counts["elsewhere"] += 1
                    continue
                counts["at a junction"] += 1
                near = lambda entry: min(math.dist(where, p) for p in entry[2])
                junction = min(
                    (e for d in driven for e in d if e[1]["junction"] in shared), key=near
                )[1]["junction"]
                seen = []
                lights_now = s["map"]["traffic_lights"][CURRENT_STEP : CURRENT_STEP + 1]
                signals_now = {e["lane_id"]: e["state"] for step in lights_now for e in step}
                for slot in (0, 1):
                    # Of the junction's lanes along the path, the one it follows best.
                    lane, link, _, _ = min((e for e in driven[slot] if e[1]["junction"] == junction), key=lambda e: e[3])
                    way = priority(link, lights, time)
                    # The scenario's own state of the lane now must be the link's.
                    if link["tl"] is not None:
                        disagree += (signals_now.get(lane) == "go") != (way is not None)
                    first = (i <= j) == (slot == 0)
                    direction = DIRECTIONS.get(link["dir"])
                    seen.append((way, first, direction, link, lane))
                    if way is not None and direction is not None:
                        agents[(way[0], direction, way[1], first)] += 1
                (way_a, first_a, dir_a, link_a, lane_a), (way_b, _, dir_b, link_b, lane_b) = seen
                # A scenario of format version 2 carries the rule itself: it must agree.
                yields_to = {l["id"]: l.get("yields_to") for l in s["map"]["lanes"]}
                for lane, other, link, foe in ((lane_a, lane_b, link_a, link_b), (lane_b, lane_a, link_b, link_a)):
                    if yields_to.get(lane) is not None:
                        disagree += (other in yields_to[lane]) != network.yields(link, foe)
                if way_a is None or way_b is None:
                    continue
                kind = way_a[0]
                one_straight = (dir_a == "straight") != (dir_b == "straight") and None not in (dir_a, dir_b)
                if one_straight:
                    straight_first[("all", first_a == (dir_a == "straight"))] += 1
                if way_a[1] != way_b[1]:
                    pairs[("state", kind, first_a == way_a[1])] += 1
                    if one_straight:
                        straight_first[("differ", first_a == (dir_a == "straight"))] += 1
                a_yields, b_yields = network.yields(link_a, link_b), network.yields(link_b, link_a)
                if a_yields != b_yields:
                    pairs[("response", kind, first_a == b_yields)] += 1
                    # Where the movements do not tell them apart, only the rule does.
                    if not one_straight:
                        pairs[("response, alike", kind, first_a == b_yields)] += 1
                    rule = "one yields, movements alike" if not one_straight else "one yields, one straight on"
                else:
                    rule = "neither yields to the other" if not (a_yields or b_yields) else "each yields"
                for name, by_id in predicted.items():
                    kept = by_id[s["scenario_id"]]
                    right = [first_there(p[1:], where) == first_a for p in kept]
                    total = sum(p[0] for p in kept) or 1.0
                    ends = [f[-1][1] if f and f[-1][0] == LAST_STEP else None for f in futures]
                    fde = None
                    if None not in ends:
                        fde = min((math.dist(p[1][-1], ends[0]) + math.dist(p[2][-1], ends[1])) / 2 for p in kept)
                    for key in (rule, "all"):
                        entry = model_order[(name, key)]
                        entry[0] += 1
                        entry[1] += right[0]
                        entry[2] += sum(p[0] for p, r in zip(kept, right) if r) / total
                        if fde is not None:
                            entry[3] += fde
                            entry[4] += 1
    if disagree:
        sys.exit(f"{dataset}: {disagree} agents' links disagree with their scenario's signal state now or right of way")
    return agents, pairs, straight_first, counts, model_order


def share(part, whole):
    return f"{100 * part / whole:.1f} % of {whole}" if whole else "–"


RULES = ("one yields, movements alike", "one yields, one straight on", "neither yields to the other", "each yields", "all")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("datasets", nargs="+")
    parser.add_argument("--split", default="val")
    parser.add_argument("--model", action="append", default=[], metavar="NAME=WEIGHTS")
    args = parser.parse_args()
    models = [tuple(m.split("=", 1)) for m in args.model]
    if any(len(m) != 2 for m in models):
        sys.exit("--model takes NAME=WEIGHTS")
    prospect = os.path.join(os.path.dirname(__file__), "..", "target", "release", "prospect")
    print("| set | junction | movement | link | agents | of those: go first |")
    print("|---|---|---|---|---|---|")
    summaries = []
    for dataset in args.datasets:
        with tempfile.TemporaryDirectory() as scratch:
            agents, pairs, straight_first, counts, model_order = measure(dataset, args.split, prospect, scratch, models)
        name = os.path.basename(os.path.normpath(dataset))
        for kind in ("light", "no light"):
            for direction in DIRECTIONS.values():
                for way in (True, False):
                    first, second = (agents[(kind, direction, way, f)] for f in (True, False))
                    if first + second:
                        print(
                            f"| {name} | {kind} | {direction} | {'has way' if way else 'yields'} | "
                            f"{first + second} | {share(first, first + second)} |"
                        )
        summaries.append((name, pairs, straight_first, counts, model_order))
    print()
    print("| set | pairs: paths apart / meet at a junction both drive through / elsewhere | "
          "both green or no light, the links' states differ: the one with way goes first (lights / no light) | "
          "… one link yields to the other (the junction's `response`): the other goes first (lights / no light) | "
          "… of those, both straight on or both turning (lights / no light) | "
          "one going straight, one turning: the straight one goes first (all / where the states differ) |")
    print("|---|---|---|---|---|---|")
    for name, pairs, straight_first, counts, _ in summaries:
        where = " / ".join(str(counts[k]) for k in ("apart", "at a junction", "elsewhere"))
        cells = [
            " / ".join(share(pairs[(by, k, True)], pairs[(by, k, True)] + pairs[(by, k, False)]) for k in ("light", "no light"))
            for by in ("state", "response", "response, alike")
        ]
        straight = [
            share(straight_first[(k, True)], straight_first[(k, True)] + straight_first[(k, False)])
            for k in ("all", "differ")
        ]
        print(f"| {name} | {where} | {' | '.join(cells)} | {' / '.join(straight)} |")
    if not models:
        return
    print()
    print("| set | model | pairs at a shared junction, both green or no light, by the junction's rule | pairs | "
          "top pair in the truth's order | score on pairs in it | joint FDE at 8 s, best of K (mean of the two agents) |")
    print("|---|---|---|---|---|---|---|")
    for name, _, _, _, model_order in summaries:
        for model, _ in models:
            for rule in RULES:
                n, top, weighted, fde, at_8s = model_order[(model, rule)]
                if n:
                    print(
                        f"| {name} | {model} | {rule} | {n} | {100 * top / n:.1f} % | {100 * weighted / n:.1f} % | "
                        f"{fde / at_8s if at_8s else math.nan:.2f} m |"
                    )

if __name__ == "__main__":
    main()
