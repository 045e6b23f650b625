// The target head's outputs `[B, T, 3]` (logit, offset x, offset y) → the log-softmax
// of the logits over each agent's real targets (−∞ for padding) and the offsets
// (zero for padding). One workgroup per agent.

const LANES: u32 = 64u;

struct Info {
    agents: u32,
    targets: u32,
    neg_inf: u32, // bits of −∞ (WGSL has no infinite literal)
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> head: array<f32>;      // [B, T, 3]
@group(0) @binding(2) var<storage, read> mask: array<f32>;      // [B, T]
@group(0) @binding(3) var<storage, read_write> log_probs: array<f32>; // [B, T]
@group(0) @binding(4) var<storage, read_write> offsets: array<f32>;   // [B, T, 2]

var<workgroup> red: array<f32, LANES>;

@compute @workgroup_size(64)
fn main(
    @builtin(local_invocation_id) lid3: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let lid = lid3.x;
    let b = wid.x + wid.y * groups.x;
    if (b >= info.agents) {
        return;
    }
    let t_count = info.targets;
    var best = -3.0e38;
    for (var t = lid; t < t_count; t = t + LANES) {
        if (mask[b * t_count + t] > 0.5) {
            best = max(best, head[(b * t_count + t) * 3u]);
        }
    }
    red[lid] = best;
    workgroupBarrier();
    for (var s = LANES / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red[lid] = max(red[lid], red[lid + s]);
        }
        workgroupBarrier();
    }
    let top = red[0];
    workgroupBarrier();
    var partial = 0.0;
    for (var t = lid; t < t_count; t = t + LANES) {
        if (mask[b * t_count + t] > 0.5) {
            partial = partial + exp(head[(b * t_count + t) * 3u] - top);
        }
    }
    red[lid] = partial;
    workgroupBarrier();
    for (var s = LANES / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red[lid] = red[lid] + red[lid + s];
        }
        workgroupBarrier();
    }
    let log_sum = top + log(red[0]);
    let neg_inf = bitcast<f32>(info.neg_inf);
    for (var t = lid; t < t_count; t = t + LANES) {
        let i = b * t_count + t;
        if (mask[i] > 0.5) {
            log_probs[i] = head[i * 3u] - log_sum;
            offsets[2u * i] = head[i * 3u + 1u];
            offsets[2u * i + 1u] = head[i * 3u + 2u];
        } else {
            log_probs[i] = neg_inf;
            offsets[2u * i] = 0.0;
            offsets[2u * i + 1u] = 0.0;
        }
    }
}
