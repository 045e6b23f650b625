// ψ over all N × N pairs, decomposed: ψ's first layer split by rows into the part for
// A's candidate and the part for B's, so U_i = side_A,i · W_top and V_j = side_B,j ·
// W_bottom + b₁ are computed once (by `linear`); here, per pair, LN(U_i + V_j), ReLU,
// and the output dot product — the N² × 2(1 + 2F) input is never materialised. With
// `pair_rule` the pair's two flags of the junction's rule (`pair_rule`) add their rows
// of ψ's first layer, the last two. One invocation per pair; pair (i, j) at i·N + j.

const MAX_H: u32 = 128u;

struct Info {
    pairs: u32, // B · N · N
    n: u32,
    h: u32,
    gamma_offset: u32,
    beta_offset: u32,
    w_offset: u32, // output weight [h, 1]
    b_offset: u32, // output bias [1]
    rule_offset: u32, // the rule's rows of the first layer [2, h]; 0xffffffff without
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> u: array<f32>; // [B·N, h]
@group(0) @binding(2) var<storage, read> v: array<f32>; // [B·N, h]
@group(0) @binding(3) var<storage, read> params: array<f32>;
@group(0) @binding(4) var<storage, read_write> logits: array<f32>; // [B, N·N]
@group(0) @binding(5) var<storage, read> rule: array<f32>; // [B·N·N, 2] (any buffer without)

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let p = gid.x + gid.y * groups.x * 64u;
    if (p >= info.pairs) {
        return;
    }
    let nn = info.n * info.n;
    let b = p / nn;
    let i = (p % nn) / info.n;
    let j = p % info.n;
    let h = info.h;
    let ui = (b * info.n + i) * h;
    let vj = (b * info.n + j) * h;
    var pre: array<f32, MAX_H>;
    var sum = 0.0;
    var gives = 0.0;
    var has = 0.0;
    if (info.rule_offset != 0xffffffffu) {
        gives = rule[2u * p];
        has = rule[2u * p + 1u];
    }
    for (var c = 0u; c < h; c = c + 1u) {
        pre[c] = u[ui + c] + v[vj + c];
        if (info.rule_offset != 0xffffffffu) {
            pre[c] = pre[c] + gives * params[info.rule_offset + c] + has * params[info.rule_offset + h + c];
        }
        sum = sum + pre[c];
    }
    let mean = sum / f32(h);
    var squares = 0.0;
    for (var c = 0u; c < h; c = c + 1u) {
        let t = pre[c] - mean;
        squares = squares + t * t;
    }
    let inv = 1.0 / sqrt(squares / f32(h) + 1e-5);
    var out = params[info.b_offset];
    for (var c = 0u; c < h; c = c + 1u) {
        let y = max((pre[c] - mean) * inv * params[info.gamma_offset + c] + params[info.beta_offset + c], 0.0);
        out = out + y * params[info.w_offset + c];
    }
    logits[p] = out;
}
