#!/usr/bin/env python3
"""Whether the link priority the scenario format drops tells who of a pair goes first
(docs/training.md, "Who goes first through a turn").

At a SUMO traffic light a movement's green is `G` (has way) or `g` (green, must yield:
a permitted turn across oncoming traffic), both WOMD's `go` in our scenarios; at a
junction without a light the connection has way (`M`) or yields (`m`, `=`, `s`, `w`,
`%`). tools/movement-priority.py counts them over a simulation; this reads them per
agent of each mined pair: the junction lane its future drives through (the first
internal lane, in the order the path enters them, whose points lie within 1.5 m of
the path on average), that lane's connection in the network, and the link's state at
the current step (step 10). Who goes first is `turn_cues::Order`: of the nearest
approach of the two future paths, within 2 m, the one there at the earlier step.

It prints, per set: per movement (left, straight, right) and priority, the agents and
the share of those on a meeting path that go first; then, over the pairs whose paths
meet and whose two links differ in priority, how often the one with way goes first,
beside how often the one going straight goes first where one turns and the other does
not (a cue of the map the model already reads).

    tools/link-priority.py [--split val] datasets/heldout-cities datasets/heldout-signals ...

Reads one split's shards (default val: the held-out sets have no other; the test split
is left alone unless named).

Needs target/release/prospect (`cargo build --release -p prospect-cli`) to turn the
shards into scenario JSON, and the SUMO files of the dataset's build (`DATASET/.work`).
"""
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
STEP_S = 0.1
ON_PATH_M = 1.5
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
        for c in root.iter("connection"):
            via = c.get("via")
            if via is None or c.get("from", "").startswith(":") or via not in shapes:
                continue
            link = {
                "dir": c.get("dir", "").lower(),
                "tl": c.get("tl"),
                "index": int(c.get("linkIndex")) if c.get("tl") else None,
                "state": c.get("state"),
            }
            self.by_ends[ends(shapes[via])] = link

    def link(self, points):
        return self.by_ends.get(ends(points))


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


def driven_link(scenario, network, path):
    """The first internal lane the path drives through and its link: `(lane id, link)`,
    or None."""
    if len(path) < 2:
        return None
    xs, ys = [p[0] for p in path], [p[1] for p in path]
    low, high = (min(xs) - ON_PATH_M, min(ys) - ON_PATH_M), (max(xs) + ON_PATH_M, max(ys) + ON_PATH_M)
    first = None
    for lane in scenario["map"]["lanes"]:
        if not lane["is_junction"] or len(lane["points"]) < 2:
            continue
        link = network.link(lane["points"])
        if link is None:
            continue
        points = lane["points"]
        if not any(low[0] <= x <= high[0] and low[1] <= y <= high[1] for x, y in points):
            continue
        if sum(distance_to_path(p, path) for p in points) / len(points) > ON_PATH_M:
            continue
        # Where along the path the lane starts: the path point nearest its first point.
        start = min(range(len(path)), key=lambda k: math.dist(path[k], points[0]))
        if first is None or start < first[0]:
            first = (start, lane["id"], link)
    return first and first[1:]


def order(own, other):
    nearest = None
    for i, p in own:
        for j, q in other:
            d = math.dist(p, q)
            if nearest is None or d < nearest[0]:
                nearest = (d, i, j)
    if nearest is None or nearest[0] > MEET_M:
        return "apart"
    return "first" if nearest[1] <= nearest[2] else "second"


def priority(link, lights, time):
    """("light", has way) or ("none", has way); None where the light is not green."""
    if link["tl"] is not None:
        c = lights.state(link["tl"], link["index"], time)
        if c not in ("G", "g"):
            return None
        return ("light", c == "G")
    return ("no light", link["state"] == "M")


def measure(dataset, split, prospect, scratch):
    agents = collections.Counter()  # (kind, dir, has way, order) -> agents
    pairs = collections.Counter()  # (kind, the one with way goes first) -> pairs
    straight_first = collections.Counter()  # the one going straight goes first -> pairs
    unmatched = disagree = 0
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
            for path in sorted(glob.glob(os.path.join(out, "*.json"))):
                with open(path, encoding="utf-8") as f:
                    s = json.load(f)
                tracks = {t["id"]: t for t in s["tracks"]}
                time = s["source"]["window_s"][0] + CURRENT_STEP * STEP_S
                futures = [future(tracks[a]) for a in s["interactive_pair"]]
                seen = []
                for slot in (0, 1):
                    driven = driven_link(s, network, [p for _, p in futures[slot]])
                    if driven is None:
                        unmatched += 1
                        seen.append(None)
                        continue
                    lane, link = driven
                    way = priority(link, lights, time)
                    # The scenario's own state of the lane now must be the link's.
                    if link["tl"] is not None:
                        now = {e["lane_id"]: e["state"] for e in s["map"]["traffic_lights"][CURRENT_STEP]}
                        disagree += (now.get(lane) == "go") != (way is not None)
                    who = order(futures[slot], futures[1 - slot])
                    direction = DIRECTIONS.get(link["dir"])
                    seen.append((way, who, direction))
                    if way is not None and direction is not None:
                        agents[(way[0], direction, way[1], who)] += 1
                if None in seen:
                    continue
                (way_a, who_a, dir_a), (way_b, _, dir_b) = seen
                if who_a == "apart" or way_a is None or way_b is None:
                    continue
                if way_a[1] != way_b[1]:
                    holder_first = (who_a == "first") == way_a[1]
                    pairs[(way_a[0] if way_a[0] == way_b[0] else "mixed", holder_first)] += 1
                    if (dir_a == "straight") != (dir_b == "straight") and None not in (dir_a, dir_b):
                        straight_a = dir_a == "straight"
                        straight_first[("differ", (who_a == "first") == straight_a)] += 1
                if (dir_a == "straight") != (dir_b == "straight") and None not in (dir_a, dir_b):
                    straight_a = dir_a == "straight"
                    straight_first[("all", (who_a == "first") == straight_a)] += 1
    if disagree:
        sys.exit(f"{dataset}: {disagree} agents' links disagree with their scenario's signal state now")
    return agents, pairs, straight_first, unmatched


def share(part, whole):
    return f"{100 * part / whole:.1f} % of {whole}" if whole else "–"


def main():
    sets, split = sys.argv[1:], "val"
    if sets[:1] == ["--split"] and len(sets) > 1:
        split, sets = sets[1], sets[2:]
    if not sets:
        sys.exit(__doc__)
    prospect = os.path.join(os.path.dirname(__file__), "..", "target", "release", "prospect")
    print("| set | junction | movement | link | agents | on a meeting path | of those: go first |")
    print("|---|---|---|---|---|---|---|")
    summaries = []
    for dataset in sets:
        with tempfile.TemporaryDirectory() as scratch:
            agents, pairs, straight_first, unmatched = measure(dataset, split, prospect, scratch)
        name = os.path.basename(os.path.normpath(dataset))
        for kind in ("light", "no light"):
            for direction in DIRECTIONS.values():
                for way in (True, False):
                    count = {who: agents[(kind, direction, way, who)] for who in ("first", "second", "apart")}
                    total = sum(count.values())
                    if total == 0:
                        continue
                    meeting = count["first"] + count["second"]
                    print(
                        f"| {name} | {kind} | {direction} | {'has way' if way else 'yields'} | {total} | "
                        f"{meeting} | {share(count['first'], meeting)} |"
                    )
        summaries.append((name, pairs, straight_first, unmatched))
    print()
    print("| set | pairs that meet, one with way: it goes first (lights / no light / one of each) | "
          "one going straight, one turning: the straight one goes first (all / where the links differ) | "
          "agents without a matched junction lane |")
    print("|---|---|---|---|")
    for name, pairs, straight_first, unmatched in summaries:
        cells = [share(pairs[(k, True)], pairs[(k, True)] + pairs[(k, False)]) for k in ("light", "no light", "mixed")]
        straight = [
            share(straight_first[(k, True)], straight_first[(k, True)] + straight_first[(k, False)])
            for k in ("all", "differ")
        ]
        print(f"| {name} | {' / '.join(cells)} | {' / '.join(straight)} | {unmatched} |")


if __name__ == "__main__":
    main()
