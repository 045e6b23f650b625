// Trajectories from the motion head's coefficients: point t of trajectory m is its end
// point e × (t + 1)/F plus a · Σ_k c_k · basis[t][k], the basis sin(kπ(t + 1)/F) of
// prospect_core::model::motion (uploaded, not computed here) and a = |e| when the
// sine terms are relative to the distance (ModelConfig::motion_relative), else 1. One
// invocation per coordinate.

struct Info {
    count: u32,     // B · M · F · 2
    steps: u32,     // F
    functions: u32, // K
    relative: u32,  // 1: the sine terms are multiplied by |e|
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> endpoints: array<f32>;    // [B·M, 2]
@group(0) @binding(2) var<storage, read> coefficients: array<f32>; // [B·M, K, 2]
@group(0) @binding(3) var<storage, read> basis: array<f32>;        // [F, K]
@group(0) @binding(4) var<storage, read_write> trajectories: array<f32>; // [B·M, F, 2]

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if (i >= info.count) {
        return;
    }
    let per = 2u * info.steps;
    let row = i / per;
    let t = (i % per) / 2u;
    let c = i % 2u;
    let k = info.functions;
    var wiggle = 0.0;
    for (var j = 0u; j < k; j = j + 1u) {
        wiggle = wiggle + basis[t * k + j] * coefficients[row * 2u * k + 2u * j + c];
    }
    let ramp = f32(t + 1u) / f32(info.steps);
    let end = vec2<f32>(endpoints[2u * row], endpoints[2u * row + 1u]);
    var amplitude = 1.0;
    if (info.relative != 0u) {
        amplitude = length(end);
    }
    trajectories[i] = endpoints[2u * row + c] * ramp + amplitude * wiggle;
}
