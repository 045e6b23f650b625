// y = act(LN(x · W [+ b] [+ add])) per row, one workgroup of 64 per row: the MLP's
// hidden layer (act = relu), and the residual layer norm of the attention layers
// (add = the residual, act = identity). The layer norm is over the out_dim outputs,
// biased variance, ε = 1e-5. `add` is read at (r / add_rows) · add_stride +
// add_offset + c, so one shared row (an agent's part of `[agent ; row]`) serves
// add_rows rows. Masked rows (has_mask, mask[r] = 0) are written as zero.

const MAX_OUT: u32 = 128u;
const LANES: u32 = 64u;

struct Info {
    rows: u32,
    in_dim: u32,
    out_dim: u32,
    relu: u32,
    w_offset: u32,
    b_offset: u32,
    has_bias: u32,
    gamma_offset: u32,
    beta_offset: u32,
    has_add: u32,
    add_rows: u32,
    add_stride: u32,
    add_offset: u32,
    has_mask: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> params: array<f32>;
@group(0) @binding(3) var<storage, read> add: array<f32>;
@group(0) @binding(4) var<storage, read> mask: array<f32>;
@group(0) @binding(5) var<storage, read_write> y: array<f32>;

var<workgroup> pre: array<f32, MAX_OUT>;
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
    let r = wid.x + wid.y * groups.x;
    if (r >= info.rows) {
        return;
    }
    let d = info.out_dim;
    var partial = 0.0;
    for (var c = lid; c < d; c = c + LANES) {
        var acc = 0.0;
        if (info.has_bias == 1u) {
            acc = params[info.b_offset + c];
        }
        for (var k = 0u; k < info.in_dim; k = k + 1u) {
            acc = acc + x[r * info.in_dim + k] * params[info.w_offset + k * d + c];
        }
        if (info.has_add == 1u) {
            acc = acc + add[(r / info.add_rows) * info.add_stride + info.add_offset + c];
        }
        pre[c] = acc;
        partial = partial + acc;
    }
    let mean = reduce_sum(lid, partial) / f32(d);
    var squares = 0.0;
    for (var c = lid; c < d; c = c + LANES) {
        let t = pre[c] - mean;
        squares = squares + t * t;
    }
    let inv = 1.0 / sqrt(reduce_sum(lid, squares) / f32(d) + 1e-5);
    var keep = true;
    if (info.has_mask == 1u) {
        keep = mask[r] > 0.5;
    }
    for (var c = lid; c < d; c = c + LANES) {
        var v = (pre[c] - mean) * inv * params[info.gamma_offset + c] + params[info.beta_offset + c];
        if (info.relu == 1u) {
            v = max(v, 0.0);
        }
        if (!keep) {
            v = 0.0;
        }
        y[r * d + c] = v;
    }
}
