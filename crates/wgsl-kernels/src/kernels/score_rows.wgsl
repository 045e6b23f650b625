// The score head's row per trajectory: [trajectory (F × 2) ; the 8 features of its end
// point ; its target's log-probability]. The end features are the target features
// (core's `point_features`): position, offset from the constant-velocity end ÷ 10 m,
// and the lengths of both with their squares. With `score_lanes` the row goes on with
// its target's `lanes` lane features (direction x, y; reachable; with `route_time` the
// time of the way there; with `right_of_way` the junction's rule): the last of the
// target's features, found by the target's index. One invocation per trajectory.

struct Info {
    rows: u32,  // B · M
    m: u32,
    steps: u32, // F
    scale: f32,
    lanes: u32, // lane features at the end of a row: 0, or ModelConfig::lane_features
    targets: u32, // T
    features: u32, // ModelConfig::target_features
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> trajectories: array<f32>; // [B·M, F, 2], scaled
@group(0) @binding(2) var<storage, read> top: array<f32>;          // [B·M]
@group(0) @binding(3) var<storage, read> cv_end: array<f32>;       // [B, 2], metres
@group(0) @binding(4) var<storage, read> features: array<f32>;     // [B, T, features]
@group(0) @binding(5) var<storage, read> chosen: array<f32>;       // [B·M]: target indices
@group(0) @binding(6) var<storage, read_write> rows: array<f32>;   // [B·M, 2F + 9 + lanes]

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = gid.x + gid.y * groups.x * 64u;
    if (r >= info.rows) {
        return;
    }
    let per = 2u * info.steps;
    let width = per + 9u + info.lanes;
    for (var i = 0u; i < per; i = i + 1u) {
        rows[r * width + i] = trajectories[r * per + i];
    }
    let b = r / info.m;
    let px = trajectories[r * per + per - 2u];
    let py = trajectories[r * per + per - 1u];
    let rx = (px * info.scale - cv_end[2u * b]) / 10.0;
    let ry = (py * info.scale - cv_end[2u * b + 1u]) / 10.0;
    let rl = sqrt(rx * rx + ry * ry);
    let al = sqrt(px * px + py * py);
    let at = r * width + per;
    rows[at] = px;
    rows[at + 1u] = py;
    rows[at + 2u] = rx;
    rows[at + 3u] = ry;
    rows[at + 4u] = rl;
    rows[at + 5u] = rl * rl;
    rows[at + 6u] = al;
    rows[at + 7u] = al * al;
    rows[at + 8u] = top[r];
    if (info.lanes > 0u) {
        let t = min(u32(chosen[r]), info.targets - 1u);
        let lane = (b * info.targets + t + 1u) * info.features - info.lanes;
        for (var f = 0u; f < info.lanes; f = f + 1u) {
            rows[at + 9u + f] = features[lane + f];
        }
    }
}
