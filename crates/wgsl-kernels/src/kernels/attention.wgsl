// ProspectNet's weighted attention, fused: one workgroup per query,
//   logit_j = (q · k_j + bias_j · Σ q) / √h      over the unmasked keys j,
//   out     = Σ_j softmax(logit)_j · v_j          (zero when every key is masked).
// K_b is not projected, so its row j is bias_j everywhere and q · k_b,j = bias_j · Σ q:
// Σ q is computed once per query. Keys stream through workgroup memory in tiles of
// TILE with an online softmax (running maximum, rescaled sums), so any number of keys
// fits the 16 KiB of workgroup storage WebGPU guarantees. The global graph is the
// same op with no bias (has_bias = 0). Query rows g of batch g / queries share keys.

const MAX_H: u32 = 128u;
const LANES: u32 = 64u;
const PER_LANE: u32 = 2u; // MAX_H / LANES
const TILE: u32 = 16u;

struct Info {
    rows: u32,    // query rows, B · queries
    queries: u32, // query rows per batch row
    keys: u32,    // M keys per batch row
    h: u32,
    has_bias: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> q: array<f32>;    // [rows, h]
@group(0) @binding(2) var<storage, read> k: array<f32>;    // [B, M, h]
@group(0) @binding(3) var<storage, read> v: array<f32>;    // [B, M, h]
@group(0) @binding(4) var<storage, read> bias: array<f32>; // [B, M]
@group(0) @binding(5) var<storage, read> mask: array<f32>; // [B, M]
@group(0) @binding(6) var<storage, read_write> out: array<f32>; // [rows, h]

var<workgroup> qs: array<f32, MAX_H>;
var<workgroup> tile: array<f32, 2048>; // TILE × MAX_H keys
var<workgroup> weights: array<f32, TILE>;
var<workgroup> red: array<f32, LANES>;
// Running maximum, running sum, the rescale factor of this tile, whether any key so far.
var<workgroup> running: array<f32, 4>;

@compute @workgroup_size(64)
fn main(
    @builtin(local_invocation_id) lid3: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let lid = lid3.x;
    let g = wid.x + wid.y * groups.x;
    if (g >= info.rows) {
        return;
    }
    let h = info.h;
    let b = g / info.queries;
    var partial = 0.0;
    for (var c = lid; c < h; c = c + LANES) {
        qs[c] = q[g * h + c];
        partial = partial + qs[c];
    }
    red[lid] = partial;
    if (lid == 0u) {
        running[0] = 0.0;
        running[1] = 0.0;
        running[3] = 0.0;
    }
    workgroupBarrier();
    for (var s = LANES / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red[lid] = red[lid] + red[lid + s];
        }
        workgroupBarrier();
    }
    let q_sum = red[0];
    let scale = 1.0 / sqrt(f32(h));
    var acc: array<f32, PER_LANE>;
    for (var t0 = 0u; t0 < info.keys; t0 = t0 + TILE) {
        for (var i = lid; i < TILE * h; i = i + LANES) {
            let j = t0 + i / h;
            var value = 0.0;
            if (j < info.keys) {
                value = k[(b * info.keys + j) * h + i % h];
            }
            tile[i] = value;
        }
        workgroupBarrier();
        if (lid < TILE) {
            let j = t0 + lid;
            var logit = -3.0e38;
            if (j < info.keys && mask[b * info.keys + j] > 0.5) {
                var dot = 0.0;
                for (var c = 0u; c < h; c = c + 1u) {
                    dot = dot + qs[c] * tile[lid * h + c];
                }
                var extra = 0.0;
                if (info.has_bias == 1u) {
                    extra = bias[b * info.keys + j] * q_sum;
                }
                logit = (dot + extra) * scale;
            }
            weights[lid] = logit;
        }
        workgroupBarrier();
        if (lid == 0u) {
            var best = -3.0e38;
            var any = false;
            for (var i = 0u; i < TILE; i = i + 1u) {
                let j = t0 + i;
                if (j < info.keys && mask[b * info.keys + j] > 0.5) {
                    best = max(best, weights[i]);
                    any = true;
                }
            }
            var factor = 1.0;
            if (any) {
                var m = best;
                if (running[3] > 0.5) {
                    m = max(running[0], best);
                    factor = exp(running[0] - m);
                }
                var total = running[1] * factor;
                for (var i = 0u; i < TILE; i = i + 1u) {
                    let j = t0 + i;
                    var w = 0.0;
                    if (j < info.keys && mask[b * info.keys + j] > 0.5) {
                        w = exp(weights[i] - m);
                    }
                    weights[i] = w;
                    total = total + w;
                }
                running[0] = m;
                running[1] = total;
                running[3] = 1.0;
            } else {
                for (var i = 0u; i < TILE; i = i + 1u) {
                    weights[i] = 0.0;
                }
            }
            running[2] = factor;
        }
        workgroupBarrier();
        let factor = running[2];
        var jj = 0u;
        for (var c = lid; c < h; c = c + LANES) {
            var a = acc[jj] * factor;
            for (var i = 0u; i < TILE; i = i + 1u) {
                let j = t0 + i;
                if (j < info.keys) {
                    a = a + weights[i] * v[(b * info.keys + j) * h + c];
                }
            }
            acc[jj] = a;
            jj = jj + 1u;
        }
        workgroupBarrier();
    }
    let total = running[1];
    var jj = 0u;
    for (var c = lid; c < h; c = c + LANES) {
        var value = 0.0;
        if (total > 0.0) {
            value = acc[jj] / total;
        }
        out[g * h + c] = value;
        jj = jj + 1u;
    }
}
