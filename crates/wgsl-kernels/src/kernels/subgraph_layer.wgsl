// One layer of the polyline subgraph for one polyline per workgroup: per vector
// relu(LN([x ; pool] · W + b)), padded vectors written as zero, then the max-pool over
// the real vectors (zero for a polyline without any: values after the ReLU are ≥ 0).
// The first layer reads the vector features alone (first = 1); later layers read the
// previous layer's vectors and pool, and the pool's part of the product, pool · W_bottom,
// is computed once per polyline. The invocations share out the polyline's
// (vector, channel) outputs; one invocation per vector takes its layer-norm statistics.

const MAX_H: u32 = 128u;
const MAX_V: u32 = 16u;
const LANES: u32 = 64u;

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
    let vectors = info.vectors;
    for (var c = lid; c < h; c = c + LANES) {
        var acc = params[info.b_offset + c];
        if (info.first == 0u) {
            for (var k = 0u; k < h; k = k + 1u) {
                acc = acc + prev_pool[g * h + k] * params[info.w_offset + (h + k) * h + c];
            }
        }
        base[c] = acc;
    }
    workgroupBarrier();
    // One (vector, channel) output per step of each invocation.
    for (var i = lid; i < vectors * h; i = i + LANES) {
        let v = i / h;
        let c = i % h;
        let row = (g * vectors + v) * info.in_dim;
        var acc = base[c];
        for (var k = 0u; k < info.in_dim; k = k + 1u) {
            acc = acc + x[row + k] * params[info.w_offset + k * h + c];
        }
        pre[i] = acc;
    }
    workgroupBarrier();
    row_stats(lid, vectors, h);
    workgroupBarrier();
    for (var c = lid; c < h; c = c + LANES) {
        let gamma = params[info.gamma_offset + c];
        let beta = params[info.beta_offset + c];
        var pooled = 0.0;
        for (var v = 0u; v < vectors; v = v + 1u) {
            let row = g * vectors + v;
            var value = max((pre[v * h + c] - stats[2u * v]) * stats[2u * v + 1u] * gamma + beta, 0.0);
            if (mask[row] < 0.5) {
                value = 0.0;
            }
            y[row * h + c] = value;
            pooled = max(pooled, value);
        }
        pool[g * h + c] = pooled;
    }
}
