// One layer of the polyline subgraph for one polyline per workgroup: per vector
// relu(LN([x ; pool] · W + b)), padded vectors written as zero, then the max-pool over
// the real vectors (zero for a polyline without any: values after the ReLU are ≥ 0).
// The first layer reads the vector features alone (first = 1); later layers read the
// previous layer's vectors and pool, and the pool's part of the product, pool · W_bottom,
// is computed once per polyline.

const MAX_H: u32 = 128u;
const LANES: u32 = 64u;
const PER_LANE: u32 = 2u; // MAX_H / LANES

struct Info {
    polylines: u32, // B · P
    vectors: u32,   // V
    in_dim: u32,    // VECTOR_FEATURES for the first layer, h after
    h: u32,
    first: u32,
    w_offset: u32,
    b_offset: u32,
    gamma_offset: u32,
    beta_offset: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> x: array<f32>;         // [B·P, V, in_dim]
@group(0) @binding(2) var<storage, read> prev_pool: array<f32>; // [B·P, h]
@group(0) @binding(3) var<storage, read> params: array<f32>;
@group(0) @binding(4) var<storage, read> mask: array<f32>;      // [B·P, V]
@group(0) @binding(5) var<storage, read_write> y: array<f32>;   // [B·P, V, h]
@group(0) @binding(6) var<storage, read_write> pool: array<f32>; // [B·P, h]

var<workgroup> base: array<f32, MAX_H>;
var<workgroup> pre: array<f32, MAX_H>;
var<workgroup> red: array<f32, LANES>;

fn reduce_sum(lid: u32, value: f32) -> f32 {
    red[lid] = value;
    workgroupBarrier();
    for (var s = LANES / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red[lid] = red[lid] + red[lid + s];
        }
        workgroupBarrier();
    }
    let total = red[0];
    workgroupBarrier();
    return total;
}

@compute @workgroup_size(64)
fn main(
    @builtin(local_invocation_id) lid3: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let lid = lid3.x;
    let g = wid.x + wid.y * groups.x;
    if (g >= info.polylines) {
        return;
    }
    let h = info.h;
    for (var c = lid; c < h; c = c + LANES) {
        var acc = params[info.b_offset + c];
        if (info.first == 0u) {
            for (var k = 0u; k < h; k = k + 1u) {
                acc = acc + prev_pool[g * h + k] * params[info.w_offset + (h + k) * h + c];
            }
        }
        base[c] = acc;
    }
    var pooled: array<f32, PER_LANE>;
    for (var v = 0u; v < info.vectors; v = v + 1u) {
        let row = g * info.vectors + v;
        var partial = 0.0;
        for (var c = lid; c < h; c = c + LANES) {
            var acc = base[c];
            for (var k = 0u; k < info.in_dim; k = k + 1u) {
                acc = acc + x[row * info.in_dim + k] * params[info.w_offset + k * h + c];
            }
            pre[c] = acc;
            partial = partial + acc;
        }
        let mean = reduce_sum(lid, partial) / f32(h);
        var squares = 0.0;
        for (var c = lid; c < h; c = c + LANES) {
            let t = pre[c] - mean;
            squares = squares + t * t;
        }
        let inv = 1.0 / sqrt(reduce_sum(lid, squares) / f32(h) + 1e-5);
        let real = mask[row] > 0.5;
        var j = 0u;
        for (var c = lid; c < h; c = c + LANES) {
            var value = max((pre[c] - mean) * inv * params[info.gamma_offset + c] + params[info.beta_offset + c], 0.0);
            if (!real) {
                value = 0.0;
            }
            y[row * h + c] = value;
            pooled[j] = max(pooled[j], value);
            j = j + 1u;
        }
    }
    var j = 0u;
    for (var c = lid; c < h; c = c + LANES) {
        pool[g * h + c] = pooled[j];
        j = j + 1u;
    }
}
