#!/usr/bin/env python3
"""Whether a movement has to yield, per turn direction, on the networks a dataset was
simulated on (docs/training.md, "Who goes first through a turn").

SUMO gives each link of a junction a priority our scenario format does not keep: at a
traffic light `G` (green with priority) against `g` (green, must yield: a permitted
left turn across oncoming traffic), both of which become WOMD's `go`; at a junction
without a light the connection's `state`, `M` (major: has way) against `m` (minor:
yields) and the rest (`=`, `s`, `w`, `%`: equal, stop, all-way stop, right before
left). This reads them off the SUMO files a dataset build keeps (`DATASET/.work/*`:
the switch states name their network) and prints, per direction (s straight, l left,
r right), the share of green time with priority at the lights, time-weighted over the
simulation, and the share of unsignalised connections that have way.

    tools/movement-priority.py datasets/heldout-cities datasets/heldout ...
"""
import collections
import glob
import os
import re
import sys
import xml.etree.ElementTree as ET

DIRECTIONS = {"s": "straight", "l": "left", "r": "right"}


def network_of(switches):
    with open(switches, encoding="utf-8") as f:
        head = f.read(4096)
    found = re.search(r'<net-file value="([^"]+)"', head)
    if not found:
        sys.exit(f"{switches}: no net-file in its header")
    return found.group(1)


def measure(dataset):
    green = collections.Counter()  # (direction, has priority) -> seconds of link green
    unsignalised = collections.Counter()  # (direction, has way) -> connections
    networks = []
    for work in sorted(glob.glob(os.path.join(dataset, ".work", "*"))):
        switches = os.path.join(work, "tls-switches.xml")
        # A generated network lies beside its simulation; a shipped one is named by it.
        local = glob.glob(os.path.join(work, "*.net.xml"))
        if local:
            net = local[0]
        elif os.path.exists(switches):
            net = network_of(switches)
        else:
            continue
        networks.append(os.path.basename(net))
        links = {}  # (tl, link index) -> direction
        for c in ET.parse(net).getroot().iter("connection"):
            direction = DIRECTIONS.get(c.get("dir", "").lower())
            if direction is None or c.get("from", "").startswith(":"):
                continue
            if c.get("tl"):
                links[(c.get("tl"), int(c.get("linkIndex")))] = direction
            else:
                unsignalised[(direction, c.get("state") == "M")] += 1
        states = collections.defaultdict(list)  # tl -> [(time, state)]
        lights = ET.parse(switches).getroot().iter("tlsState") if os.path.exists(switches) else []
        for s in lights:
            states[s.get("id")].append((float(s.get("time")), s.get("state")))
        for tl, switches_of in states.items():
            switches_of.sort()
            # Each state holds until the next switch; the last one's length is unknown.
            for (t0, state), (t1, _) in zip(switches_of, switches_of[1:]):
                for i, c in enumerate(state):
                    direction = links.get((tl, i))
                    if direction and c in "Gg":
                        green[(direction, c == "G")] += t1 - t0
    return networks, green, unsignalised


def share(counter, direction):
    yes, no = counter[(direction, True)], counter[(direction, False)]
    return f"{100 * yes / (yes + no):.1f}% of {yes + no:,.0f}" if yes + no else "–"


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    print("| set | networks | lights: green with priority, left | straight | right "
          "| no light: connections with way, left | straight | right |")
    print("|---|---|---|---|---|---|---|---|")
    for dataset in sys.argv[1:]:
        networks, green, unsignalised = measure(dataset)
        if not networks:
            sys.exit(f"{dataset}: no SUMO files under .work (build it with `cargo xtask dataset`)")
        cells = [share(green, d) for d in ("left", "straight", "right")]
        cells += [share(unsignalised, d) for d in ("left", "straight", "right")]
        print(f"| {os.path.basename(dataset.rstrip('/'))} | {len(networks)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
