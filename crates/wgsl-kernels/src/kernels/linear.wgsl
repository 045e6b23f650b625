// y = act(x · W + b [+ add]), one invocation per output element.
//
// x: [rows, in_dim]; W [in_dim, out_dim] (burn's Linear layout) at w_offset and b
// [out_dim] at b_offset in the model's one parameter buffer. Row r belongs to batch
// row r / in_rows_per_batch and lands at out row
// (r / in_rows_per_batch) · out_rows_per_batch + out_row_offset + r % in_rows_per_batch,
// so two products can fill one [keys ; context] tensor. `add` (when has_add) is read
// at r · add_stride + add_offset + o. Rows beyond the 65,535 workgroups one dispatch
// dimension allows wrap into z.

struct Info {
    rows: u32,
    in_dim: u32,
    out_dim: u32,
    activation: u32, // 0 = identity, 1 = relu
    w_offset: u32,
    b_offset: u32,
    has_bias: u32,
    has_add: u32,
    in_rows_per_batch: u32,
    out_rows_per_batch: u32,
    out_row_offset: u32,
    add_stride: u32,
    add_offset: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> params: array<f32>;
@group(0) @binding(3) var<storage, read> add: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;

@compute @workgroup_size(64)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let o = gid.x;
    let r = gid.y + gid.z * groups.y;
    if (o >= info.out_dim || r >= info.rows) {
        return;
    }
    var acc = 0.0;
    if (info.has_bias == 1u) {
        acc = params[info.b_offset + o];
    }
    let x_row = r * info.in_dim;
    for (var k = 0u; k < info.in_dim; k = k + 1u) {
        acc = acc + x[x_row + k] * params[info.w_offset + k * info.out_dim + o];
    }
    if (info.has_add == 1u) {
        acc = acc + add[r * info.add_stride + info.add_offset + o];
    }
    if (info.activation == 1u) {
        acc = max(acc, 0.0);
    }
    let b = r / info.in_rows_per_batch;
    let out_row = b * info.out_rows_per_batch + info.out_row_offset + r % info.in_rows_per_batch;
    y[out_row * info.out_dim + o] = acc;
}
