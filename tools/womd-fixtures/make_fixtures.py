#!/usr/bin/env python3
"""WOMD fixtures written by the official library, and the decoding of our submission.

1. Writes TFRecord files of `Scenario` protos with the official `scenario_pb2` and
   TensorFlow's TFRecord writer: an interactive file (91 states; every map feature
   kind, validity gaps with WOMD's −1 fill, large track and feature ids, fields our
   format does not carry, lane boundaries and laser data we skip as unknown) and a
   test-split file (11 states, no future). Beside them, `expected.json`: what the
   import must produce, written independently of the Rust code.
2. If `submission.bin` exists (our writer's output, see docs/womd.md), decodes it with
   the official `motion_submission_pb2`, checks it and writes `submission.txt`.

Run outside CI (needs TensorFlow and waymo-open-dataset; see tools/womd-golden):

    /tmp/wod/bin/python tools/womd-fixtures/make_fixtures.py
"""

import json
import math
import os
import sys

import tensorflow as tf
from google.protobuf import text_format
from waymo_open_dataset.protos import map_pb2, motion_submission_pb2, scenario_pb2

OUT = os.path.join(os.path.dirname(__file__), "../../crates/data/tests/fixtures/womd")
TYPES = {0: "other", 1: "vehicle", 2: "pedestrian", 3: "cyclist", 4: "other"}
LINE_KINDS = ["unknown", "broken_single_white", "solid_single_white", "solid_double_white", "broken_single_yellow",
              "broken_double_yellow", "solid_single_yellow", "solid_double_yellow", "passing_double_yellow"]
EDGE_KINDS = ["unknown", "boundary", "median"]


def add_track(s, tid, kind, steps, x0, y0, heading, speed, invalid=()):
    t = s.tracks.add()
    t.id = tid
    t.object_type = kind
    for k in range(steps):
        st = t.states.add()
        if k in invalid:
            # WOMD convention: invalid states hold −1 everywhere.
            st.center_x = st.center_y = st.center_z = -1
            st.length = st.width = st.height = st.heading = st.velocity_x = st.velocity_y = -1
            st.valid = False
            continue
        st.center_x = x0 + speed * math.cos(heading) * 0.1 * k
        st.center_y = y0 + speed * math.sin(heading) * 0.1 * k
        st.center_z = 12.5
        st.length, st.width, st.height = (4.8, 2.1, 1.6) if kind == 1 else (0.9, 0.9, 1.8)
        st.heading = heading
        st.velocity_x = speed * math.cos(heading)
        st.velocity_y = speed * math.sin(heading)
        st.valid = True


def polyline(msg, points):
    for x, y in points:
        p = msg.add()
        p.x, p.y, p.z = x, y, 3.25


def interactive(scenario_id, steps, offset):
    s = scenario_pb2.Scenario()
    s.scenario_id = scenario_id
    s.timestamps_seconds.extend([0.1 * k for k in range(steps)])
    s.current_time_index = 10
    ox, oy = 4_123_456.25 + offset, -2_345_678.5
    add_track(s, 7, 1, steps, ox, oy, 0.3, 8.0, invalid={0, 1, 45})
    add_track(s, 2147483000, 1, steps, ox + 30, oy - 10, 2.0, 6.5, invalid={60, 61, 62} if steps > 11 else {})
    add_track(s, 42, 2, steps, ox - 5, oy + 8, -1.2, 1.3)
    add_track(s, 99, 3, steps, ox + 12, oy + 3, 1.0, 4.0, invalid=set(range(steps)) - {10, 11, 12} if steps > 11 else {0})
    add_track(s, 5, 4, steps, ox + 2, oy - 2, 0.0, 0.0)
    add_track(s, 6, 0, steps, ox - 9, oy - 9, 0.5, 2.0)
    s.sdc_track_index = 5
    s.objects_of_interest.extend([7, 2147483000])
    for i in (0, 1, 3):
        r = s.tracks_to_predict.add()
        r.track_index = i
        r.difficulty = 2
    # Lanes: topology, neighbours, boundaries (not carried), a large id, a 1-point lane.
    f = s.map_features.add()
    f.id = 1001
    f.lane.speed_limit_mph = 25.0
    f.lane.type = 2
    f.lane.interpolating = True
    polyline(f.lane.polyline, [(ox + k * 5.0, oy + k * 1.5) for k in range(5)])
    f.lane.entry_lanes.append(1002)
    f.lane.exit_lanes.extend([1003, 999999])
    n = f.lane.left_neighbors.add()
    n.feature_id = 1002
    n.self_start_index, n.self_end_index = 0, 4
    b = n.boundaries.add()
    b.lane_start_index, b.boundary_feature_id, b.boundary_type = 1, 2001, 1
    rb = f.lane.right_boundaries.add()
    rb.boundary_feature_id, rb.boundary_type = 3001, 2
    f = s.map_features.add()
    f.id = 1002
    f.lane.type = 1
    polyline(f.lane.polyline, [(ox, oy + 3.5), (ox + 20, oy + 9.5)])
    f.lane.exit_lanes.append(1001)
    n = f.lane.right_neighbors.add()
    n.feature_id = 1001
    f = s.map_features.add()
    f.id = 1003
    f.lane.type = 2
    polyline(f.lane.polyline, [(ox + 20, oy + 6), (ox + 40, oy + 9), (ox + 60, oy + 8)])
    f.lane.entry_lanes.append(1001)
    f = s.map_features.add()
    f.id = 9_000_000_000
    f.lane.type = 3
    polyline(f.lane.polyline, [(ox - 10, oy - 4), (ox + 30, oy - 4)])
    f = s.map_features.add()
    f.id = 1004
    f.lane.type = 2
    polyline(f.lane.polyline, [(ox + 70, oy)])
    for kind in range(9):
        f = s.map_features.add()
        f.id = 2001 + kind
        f.road_line.type = kind
        polyline(f.road_line.polyline, [(ox, oy + 2 + kind), (ox + 50, oy + 2 + kind)])
    for kind in range(3):
        f = s.map_features.add()
        f.id = 3001 + kind
        f.road_edge.type = kind
        polyline(f.road_edge.polyline, [(ox, oy - 6 - kind), (ox + 25, oy - 6 - kind), (ox + 50, oy - 7 - kind)])
    f = s.map_features.add()
    f.id = 4001
    f.stop_sign.lane.extend([1001, 777])
    f.stop_sign.position.x, f.stop_sign.position.y, f.stop_sign.position.z = ox + 19, oy + 5.5, 3.0
    for fid, field in ((5001, "crosswalk"), (5002, "speed_bump"), (5003, "driveway")):
        f = s.map_features.add()
        f.id = fid
        polyline(getattr(f, field).polygon, [(ox, oy), (ox + 3, oy), (ox + 3, oy + 3), (ox, oy + 3)])
    for k in range(steps):
        d = s.dynamic_map_states.add()
        ls = d.lane_states.add()
        ls.lane = 1001
        ls.state = k % 9
        ls.stop_point.x, ls.stop_point.y, ls.stop_point.z = ox + 19, oy + 5.5, 3.0
        if k % 10 == 0:
            gone = d.lane_states.add()
            gone.lane = 424242
            gone.state = 4
    # Laser data: a field our messages do not declare (skipped as unknown).
    s.compressed_frame_laser_data.add().pose.transform.extend([1.0] * 16)
    return s


def expected(s):
    """What our import must give, written from the WOMD definitions, not the Rust code."""
    lanes = [f for f in s.map_features if f.WhichOneof("feature_data") == "lane" and len(f.lane.polyline) >= 2]
    lane_ids = {f.id for f in lanes}
    keep = lambda ids: [i for i in ids if i in lane_ids]
    steps = len(s.tracks[0].states)
    return {
        "scenario_id": s.scenario_id,
        "has_future": steps == 91,
        "steps": steps,
        "window_s": [s.timestamps_seconds[0], s.timestamps_seconds[-1]],
        "tracks": [
            {
                "id": t.id,
                "object_type": TYPES[t.object_type],
                "valid": [st.valid for st in t.states],
                "x": [st.center_x for st in t.states],
                "y": [st.center_y for st in t.states],
                "heading": [st.heading for st in t.states],
                "length": [st.length for st in t.states],
            }
            for t in s.tracks
        ],
        "lanes": [
            {
                "id": f.id,
                "points": [[p.x, p.y] for p in f.lane.polyline],
                "predecessors": keep(f.lane.entry_lanes),
                "successors": keep(f.lane.exit_lanes),
                "left_neighbors": keep([n.feature_id for n in f.lane.left_neighbors]),
                "right_neighbors": keep([n.feature_id for n in f.lane.right_neighbors]),
                "is_junction": f.lane.interpolating,
                "lane_type": ["undefined", "freeway", "surface_street", "bike_lane"][f.lane.type],
                "speed_limit_mph": f.lane.speed_limit_mph if f.lane.HasField("speed_limit_mph") else None,
            }
            for f in lanes
        ],
        "road_lines": [[f.id, LINE_KINDS[f.road_line.type]] for f in s.map_features if f.WhichOneof("feature_data") == "road_line"],
        "road_edges": [[f.id, EDGE_KINDS[f.road_edge.type]] for f in s.map_features if f.WhichOneof("feature_data") == "road_edge"],
        "stop_lines": [[f.id, keep(f.stop_sign.lane), [f.stop_sign.position.x, f.stop_sign.position.y]]
                       for f in s.map_features if f.WhichOneof("feature_data") == "stop_sign"],
        "signals_per_step": [len([ls for ls in d.lane_states if ls.lane in lane_ids]) for d in s.dynamic_map_states],
        "interactive_pair": list(s.objects_of_interest),
        "tracks_to_predict": [s.tracks[r.track_index].id for r in s.tracks_to_predict],
        "polygons": sum(f.WhichOneof("feature_data") in ("crosswalk", "speed_bump", "driveway") for f in s.map_features),
    }


def write(name, scenarios):
    with tf.io.TFRecordWriter(os.path.join(OUT, name)) as w:
        for s in scenarios:
            w.write(s.SerializeToString())


def decode_submission():
    path = os.path.join(OUT, "submission.bin")
    if not os.path.exists(path):
        print("no submission.bin yet: run the predict command of docs/womd.md first", file=sys.stderr)
        return
    sub = motion_submission_pb2.MotionChallengeSubmission()
    sub.ParseFromString(open(path, "rb").read())
    assert sub.submission_type == motion_submission_pb2.MotionChallengeSubmission.INTERACTION_PREDICTION
    assert sub.account_name and sub.unique_method_name and sub.authors
    for sp in sub.scenario_predictions:
        assert sp.WhichOneof("prediction_set") == "joint_prediction", sp.scenario_id
        assert 1 <= len(sp.joint_prediction.joint_trajectories) <= 6
        for jt in sp.joint_prediction.joint_trajectories:
            assert len(jt.trajectories) == 2
            for ot in jt.trajectories:
                assert len(ot.trajectory.center_x) == 16 and len(ot.trajectory.center_y) == 16
    # Every byte was understood: discarding unknown fields changes nothing, and the
    # official encoding of the decoded message is byte for byte ours.
    data = open(path, "rb").read()
    full = sub.SerializeToString()
    sub.DiscardUnknownFields()
    assert sub.SerializeToString() == full, "our submission holds fields the official proto does not know"
    assert full == data, "the official encoding differs from ours"
    with open(os.path.join(OUT, "submission.txt"), "w") as f:
        f.write(text_format.MessageToString(sub))
    print(f"decoded {len(sub.scenario_predictions)} scenario predictions into submission.txt", file=sys.stderr)


def main():
    os.makedirs(OUT, exist_ok=True)
    full = [interactive("fixture-interactive-1", 91, 0.0), interactive("fixture-interactive-2", 91, 250.0)]
    test = [interactive("fixture-test-1", 11, 500.0)]
    write("official-interactive.tfrecord", full)
    write("official-test.tfrecord-00000-of-00001", test)
    with open(os.path.join(OUT, "expected.json"), "w") as f:
        json.dump({"interactive": [expected(s) for s in full], "test": [expected(s) for s in test]}, f)
    decode_submission()


if __name__ == "__main__":
    main()
