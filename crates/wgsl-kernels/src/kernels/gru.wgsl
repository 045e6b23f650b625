// The candidate GRU (burn's Gru, reset_after = true) over every stride-th point of
// each candidate (scaled), one workgroup per candidate; the hidden state lives in
// workgroup memory. z = σ(x W_z + b_z + h W'_z + b'_z), r = σ(…),
// n = tanh(x W_n + b_n + r ⊙ (h W'_n + b'_n)), h ← (1 − z) ⊙ n + z ⊙ h, from h = 0.
// σ and tanh arguments are clamped to ±30 (some exp implementations overflow).

const MAX_H: u32 = 128u;
const LANES: u32 = 64u;
const PER_LANE: u32 = 2u;

struct Info {
    sequences: u32, // B · N
    steps: u32,     // S = F / stride
    stride: u32,
    points: u32,    // F
    h: u32,
    scale: f32,
    _pad0: u32,
    _pad1: u32,
    // Offsets of (input weight, input bias, hidden weight, hidden bias) per gate.
    update: vec4<u32>,
    reset: vec4<u32>,
    new_gate: vec4<u32>,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> trajectories: array<f32>; // [B·N, F, 2], metres
@group(0) @binding(2) var<storage, read> params: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;     // [B·N, h]

var<workgroup> state: array<f32, MAX_H>;

fn sigmoid(v: f32) -> f32 {
    return 1.0 / (1.0 + exp(-clamp(v, -30.0, 30.0)));
}

fn input_part(gate: vec4<u32>, x0: f32, x1: f32, c: u32) -> f32 {
    let h = info.h;
    return params[gate.y + c] + x0 * params[gate.x + c] + x1 * params[gate.x + h + c];
}

fn hidden_part(gate: vec4<u32>, c: u32) -> f32 {
    let h = info.h;
    var acc = params[gate.w + c];
    for (var k = 0u; k < h; k = k + 1u) {
        acc = acc + state[k] * params[gate.z + k * h + c];
    }
    return acc;
}

@compute @workgroup_size(64)
fn main(
    @builtin(local_invocation_id) lid3: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let lid = lid3.x;
    let g = wid.x + wid.y * groups.x;
    if (g >= info.sequences) {
        return;
    }
    let h = info.h;
    for (var c = lid; c < h; c = c + LANES) {
        state[c] = 0.0;
    }
    workgroupBarrier();
    for (var k = 0u; k < info.steps; k = k + 1u) {
        let t = (k + 1u) * info.stride - 1u;
        let x0 = trajectories[(g * info.points + t) * 2u] / info.scale;
        let x1 = trajectories[(g * info.points + t) * 2u + 1u] / info.scale;
        var next: array<f32, PER_LANE>;
        var j = 0u;
        for (var c = lid; c < h; c = c + LANES) {
            let z = sigmoid(input_part(info.update, x0, x1, c) + hidden_part(info.update, c));
            let r = sigmoid(input_part(info.reset, x0, x1, c) + hidden_part(info.reset, c));
            let n = tanh(clamp(input_part(info.new_gate, x0, x1, c) + r * hidden_part(info.new_gate, c), -30.0, 30.0));
            next[j] = n * (1.0 - z) + z * state[c];
            j = j + 1u;
        }
        workgroupBarrier();
        j = 0u;
        for (var c = lid; c < h; c = c + LANES) {
            state[c] = next[j];
            j = j + 1u;
        }
        workgroupBarrier();
    }
    for (var c = lid; c < h; c = c + LANES) {
        out[g * h + c] = state[c];
    }
}
