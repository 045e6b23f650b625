// One agent's side of ψ's input per candidate: [probability ; trajectory ÷ scale ;
// the agent's embedding] (1 + 2F + h values). One invocation per value.

struct Info {
    count: u32,      // B · N · (1 + 2F + h)
    width: u32,      // 1 + 2F + h
    scale: f32,
    n: u32,          // candidates per batch row
    trajectory: u32, // 2F
    hidden: u32,     // h
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> probs: array<f32>;        // [B·N]
@group(0) @binding(2) var<storage, read> trajectories: array<f32>; // [B·N, 2F], metres
@group(0) @binding(3) var<storage, read> agents: array<f32>;       // [B, h]
@group(0) @binding(4) var<storage, read_write> sides: array<f32>;  // [B·N, 1 + 2F + h]

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 64u;
    if (i >= info.count) {
        return;
    }
    let row = i / info.width;
    let k = i % info.width;
    if (k == 0u) {
        sides[i] = probs[row];
    } else if (k <= info.trajectory) {
        sides[i] = trajectories[row * info.trajectory + k - 1u] / info.scale;
    } else {
        sides[i] = agents[(row / info.n) * info.hidden + k - 1u - info.trajectory];
    }
}
