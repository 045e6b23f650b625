// y = act(x · W + b), one invocation per output element.
//
// x: [rows, in_dim]; params: W as [in_dim, out_dim] (burn's Linear layout) at
// w_offset, then b [out_dim] at b_offset — one buffer per op keeps the binding count
// far below WebGPU's 8 storage buffers per stage. Rows beyond the 65535 workgroups one
// dispatch dimension allows wrap into z.

struct Info {
    rows: u32,
    in_dim: u32,
    out_dim: u32,
    activation: u32, // 0 = identity, 1 = relu
    w_offset: u32,
    b_offset: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> params: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;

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
    // Same accumulation order as the CPU reference: bias, then k = 0, 1, …
    var acc = params[info.b_offset + o];
    let x_row = r * info.in_dim;
    for (var k = 0u; k < info.in_dim; k = k + 1u) {
        acc = acc + x[x_row + k] * params[info.w_offset + k * info.out_dim + o];
    }
    if (info.activation == 1u) {
        acc = max(acc, 0.0);
    }
    y[r * info.out_dim + o] = acc;
}
