// y = act(LN(x · W [+ b] [+ add])) per row: the MLP's hidden layer (act = relu), and
// the residual layer norm of the attention layers (add = the residual, act =
// identity). The layer norm is over the out_dim outputs, biased variance, ε = 1e-5.
// `add` is read at (r / add_rows) · add_stride + add_offset + c, so one shared row (an
// agent's part of `[agent ; row]`) serves add_rows rows. Masked rows (has_mask,
// mask[r] = 0) are written as zero.
//
// A workgroup takes ROWS rows: the invocations share out its (row, channel) outputs,
// then one invocation per row takes its mean and variance — two barriers per
// workgroup, not a reduction tree per row.

const MAX_OUT: u32 = 128u;
const LANES: u32 = 64u;
const ROWS: u32 = 16u;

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


@compute @workgroup_size(64)
fn main(
    @builtin(local_invocation_id) lid3: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let lid = lid3.x;
    let r0 = (wid.x + wid.y * groups.x) * ROWS;
    if (r0 >= info.rows) {
        return;
    }
    let count = min(ROWS, info.rows - r0);
    let d = info.out_dim;
    // One (row, channel) output per step of each invocation.
    for (var i = lid; i < count * d; i = i + LANES) {
        let r = r0 + i / d;
        let c = i % d;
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
        pre[i] = acc;
    }
    workgroupBarrier();
    row_stats(lid, count, d);
    workgroupBarrier();
    for (var c = lid; c < d; c = c + LANES) {
        let g = params[info.gamma_offset + c];
        let b = params[info.beta_offset + c];
        for (var i = 0u; i < count; i = i + 1u) {
            var v = (pre[i * d + c] - stats[2u * i]) * stats[2u * i + 1u] * g + b;
            if (info.relu == 1u) {
                v = max(v, 0.0);
            }
            if (info.has_mask == 1u && mask[r0 + i] < 0.5) {
                v = 0.0;
            }
            y[(r0 + i) * d + c] = v;
        }
    }
}
