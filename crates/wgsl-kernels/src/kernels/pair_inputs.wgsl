// ψ's naive input, materialised: row (b, i, j) = [side_A,i ; side_B,j], with
// `pair_rule` followed by the pair's two flags of the junction's rule (the peer and
// test oracle of the decomposed `pair_scores`, run through `linear_norm` and
// `linear`). One invocation per value.

struct Info {
    count: u32, // B · N · N · (2W + R)
    n: u32,
    width: u32, // W = 1 + 2F + h
    rule: u32,  // R: 2 with the rule, else 0
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> a: array<f32>; // [B·N, W]
@group(0) @binding(2) var<storage, read> b: array<f32>; // [B·N, W]
@group(0) @binding(3) var<storage, read_write> rows: array<f32>; // [B·N·N, 2W + R]
@group(0) @binding(4) var<storage, read> rule: array<f32>; // [B·N·N, R] (any buffer when R = 0)

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let idx = gid.x + gid.y * groups.x * 64u;
    if (idx >= info.count) {
        return;
    }
    let w2 = 2u * info.width;
    let row = idx / (w2 + info.rule);
    let k = idx % (w2 + info.rule);
    let nn = info.n * info.n;
    let batch = row / nn;
    let i = (row % nn) / info.n;
    let j = row % info.n;
    if (k < info.width) {
        rows[idx] = a[(batch * info.n + i) * info.width + k];
    } else if (k < w2) {
        rows[idx] = b[(batch * info.n + j) * info.width + k - info.width];
    } else {
        rows[idx] = rule[row * info.rule + k - w2];
    }
}
