#!/usr/bin/env python3
"""Widens a weights file to a config that reads more inputs, as the same function.

    tools/widen.py FROM TO [--score-lanes] [--route-time] [--right-of-way] [--pair-rule]

FROM's config gets `score_lanes`, `route_time`, `right_of_way` and/or `pair_rule` set (docs/model.md), and each
first layer that reads the new inputs gets zero input rows appended where they enter
(`*.input.weight` is [in, out]; the new features are the last of each row):
- `--score-lanes`: the score head reads each trajectory's target's lane features, three
  rows (direction x, y; reachable), four with `route_time`;
- `--route-time`: the target head reads the time of the way to each target, one row, and a
  score head that reads the lane features one more;
- `--right-of-way`: the target head reads the junction's rule between each target's way and
  the other agent, two rows after the time, and a score head that reads the lane features
  two more;
- `--pair-rule` (a joint file): ψ reads the junction's rule between the links of each
  candidate pair's targets, two rows after both sides' rows.
A model from TO predicts what FROM's does until training moves the new rows.
"""
import argparse
import json
import struct

LANE_FEATURES = 3  # prospect_core::model::input::LANE_FEATURES
RIGHT_OF_WAY_FEATURES = 2  # prospect_core::model::input::RIGHT_OF_WAY_FEATURES
PAIR_RULE_FEATURES = 2  # prospect_core::model::input::PAIR_RULE_FEATURES
FLAGS = ("score_lanes", "route_time", "right_of_way", "pair_rule")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source")
    parser.add_argument("target")
    parser.add_argument("--score-lanes", action="store_true")
    parser.add_argument("--route-time", action="store_true")
    parser.add_argument("--right-of-way", action="store_true")
    parser.add_argument("--pair-rule", action="store_true")
    args = parser.parse_args()

    src = open(args.source, "rb").read()
    n = struct.unpack("<Q", src[:8])[0]
    header, data = json.loads(src[8 : 8 + n]), src[8 + n :]
    meta = header.pop("__metadata__")
    config = json.loads(meta["prospectnet_config"])
    before = {f: config.get(f, False) for f in FLAGS}
    after = {f: before[f] or getattr(args, f) for f in FLAGS}
    # prospect_core::model::config::ModelConfig::lane_features
    lane = lambda c: LANE_FEATURES + c["route_time"] + RIGHT_OF_WAY_FEATURES * c["right_of_way"]
    # Zero rows are appended at the end of each row: right for every widening but
    # the time added below a rule already there (a row holds the time, then the rule).
    if before["right_of_way"] and not before["route_time"] and after["route_time"]:
        raise SystemExit("the route time goes before the right of way in a row: widen with --route-time before --right-of-way")
    if after["pair_rule"] and "pair.mlp.input.weight" not in header:
        raise SystemExit("--pair-rule: a marginal-stage file has no pair scorer")
    rows = {
        "heads.target.input.weight": lane(after) - lane(before),
        "heads.score.input.weight": (lane(after) if after["score_lanes"] else 0) - (lane(before) if before["score_lanes"] else 0),
        "pair.mlp.input.weight": PAIR_RULE_FEATURES * (after["pair_rule"] - before["pair_rule"]),
    }
    config.update(after)
    meta["prospectnet_config"] = json.dumps(config)

    out, blobs, at = {"__metadata__": meta}, [], 0
    for name, t in sorted(header.items(), key=lambda kv: kv[1]["data_offsets"][0]):
        blob, shape = data[t["data_offsets"][0] : t["data_offsets"][1]], list(t["shape"])
        extra = rows.get(name, 0)
        if extra:
            if t["dtype"] != "F32" or len(shape) != 2:
                raise SystemExit(f"{name}: expected an F32 [in, out] matrix, got {t['dtype']} {shape}")
            blob += bytes(extra * shape[1] * 4)
            shape[0] += extra
        out[name] = {"dtype": t["dtype"], "shape": shape, "data_offsets": [at, at + len(blob)]}
        blobs.append(blob)
        at += len(blob)
    text = json.dumps(out).encode()
    text += b" " * (-len(text) % 8)
    open(args.target, "wb").write(struct.pack("<Q", len(text)) + text + b"".join(blobs))


if __name__ == "__main__":
    main()
