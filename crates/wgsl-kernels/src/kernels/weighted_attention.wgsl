// ProspectNet's weighted attention, batched: for each query b and output channel c,
//   logit_j = (q_b · k_bj + bias_bj · Σ q_b) / √e   over the unmasked keys j,
//   out_bc  = Σ_j softmax(logit)_j · v_bjc          (0 when every key is masked).
// One invocation per (b, c); the logits are recomputed per channel, which keeps the
// kernel free of shared memory and barriers (m and e are small in this model).

struct Info {
    batch: u32,
    keys: u32,   // m
    dim: u32,    // e
    _pad: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> q: array<f32>;          // [batch, e]
@group(0) @binding(2) var<storage, read> k: array<f32>;          // [batch, m, e]
@group(0) @binding(3) var<storage, read> v: array<f32>;          // [batch, m, e]
@group(0) @binding(4) var<storage, read> bias_mask: array<f32>;  // [batch, m, 2]: bias, mask (0/1)
@group(0) @binding(5) var<storage, read_write> out: array<f32>;  // [batch, e]

fn logit(b: u32, j: u32, q_sum: f32, scale: f32) -> f32 {
    var dot = 0.0;
    for (var i = 0u; i < info.dim; i = i + 1u) {
        dot = dot + q[b * info.dim + i] * k[(b * info.keys + j) * info.dim + i];
    }
    return (dot + bias_mask[(b * info.keys + j) * 2u] * q_sum) * scale;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    let b = gid.y;
    if (c >= info.dim || b >= info.batch) {
        return;
    }
    var q_sum = 0.0;
    for (var i = 0u; i < info.dim; i = i + 1u) {
        q_sum = q_sum + q[b * info.dim + i];
    }
    let scale = 1.0 / sqrt(f32(info.dim));
    // Softmax with the maximum subtracted first, over the unmasked keys only.
    var best = -3.4e38;
    var any = false;
    for (var j = 0u; j < info.keys; j = j + 1u) {
        if (bias_mask[(b * info.keys + j) * 2u + 1u] > 0.5) {
            best = max(best, logit(b, j, q_sum, scale));
            any = true;
        }
    }
    var total = 0.0;
    var acc = 0.0;
    if (any) {
        for (var j = 0u; j < info.keys; j = j + 1u) {
            if (bias_mask[(b * info.keys + j) * 2u + 1u] > 0.5) {
                let w = exp(logit(b, j, q_sum, scale) - best);
                total = total + w;
                acc = acc + w * v[(b * info.keys + j) * info.dim + c];
            }
        }
        acc = acc / total;
    }
    out[b * info.dim + c] = acc;
}
