// The key rows of a joint layer, per batch row: [the other agent's N candidates ; the
// P context rows] (the candidates left out in the ablation, candidates = 0). K_b's
// row is the candidate's probability, or 1/H for each of the H real context rows; the
// mask is 1 for every candidate and the polyline mask for the context. One invocation
// per key row.

struct Info {
    rows: u32,       // B · (N + P) (or B · P)
    candidates: u32, // N, or 0
    polylines: u32,  // P
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> probs: array<f32>;         // [B, N]
@group(0) @binding(2) var<storage, read> polyline_mask: array<f32>; // [B, P]
@group(0) @binding(3) var<storage, read_write> bias: array<f32>;    // [B, N + P]
@group(0) @binding(4) var<storage, read_write> mask: array<f32>;    // [B, N + P]

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if (i >= info.rows) {
        return;
    }
    let per = info.candidates + info.polylines;
    let b = i / per;
    let j = i % per;
    if (j < info.candidates) {
        bias[i] = probs[b * info.candidates + j];
        mask[i] = 1.0;
        return;
    }
    var real = 0.0;
    for (var p = 0u; p < info.polylines; p = p + 1u) {
        real = real + polyline_mask[b * info.polylines + p];
    }
    let m = polyline_mask[b * info.polylines + j - info.candidates];
    bias[i] = m / max(real, 1.0);
    mask[i] = m;
}
