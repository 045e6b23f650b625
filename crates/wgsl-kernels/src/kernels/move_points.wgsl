// Candidates moved between agent frames: q = R p + t per batch row, with
// [cos, sin, tx, ty] from core's `FrameMove::relative`. One invocation per point.

struct Info {
    points: u32,           // B · N · F
    points_per_batch: u32, // N · F
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> moves: array<f32>; // [B, 4]
@group(0) @binding(2) var<storage, read> points: array<f32>; // [B·N·F, 2]
@group(0) @binding(3) var<storage, read_write> moved: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if (i >= info.points) {
        return;
    }
    let b = i / info.points_per_batch;
    let c = moves[4u * b];
    let s = moves[4u * b + 1u];
    let x = points[2u * i];
    let y = points[2u * i + 1u];
    moved[2u * i] = c * x - s * y + moves[4u * b + 2u];
    moved[2u * i + 1u] = s * x + c * y + moves[4u * b + 3u];
}
