// The M best targets of each agent (log-probability descending, index ascending: the
// CPU's tie-break), moved by their offsets, with their indices (by which the score
// rows find their lane features and a candidate its link), and the margin of the
// decision at the boundary (the M-th against the next). One workgroup per agent: M + 1 rounds of a
// parallel arg-max over the targets not yet taken, marked in a workgroup bitmask.

const LANES: u32 = 64u;
const MAX_TARGETS: u32 = 16384u;

struct Info {
    agents: u32,
    targets: u32,
    m: u32,
    inf: u32, // bits of +∞
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> log_probs: array<f32>; // [B, T]
@group(0) @binding(2) var<storage, read> targets: array<f32>;   // [B, T, 2]
@group(0) @binding(3) var<storage, read> offsets: array<f32>;   // [B, T, 2]
@group(0) @binding(4) var<storage, read_write> endpoints: array<f32>; // [B, M, 2]
@group(0) @binding(5) var<storage, read_write> top: array<f32>;       // [B, M]
@group(0) @binding(6) var<storage, read_write> margins: array<f32>;   // [B, 2]
@group(0) @binding(7) var<storage, read_write> chosen: array<f32>;    // [B, M]: target indices

var<workgroup> taken: array<u32, 512>; // MAX_TARGETS bits
var<workgroup> best_value: array<f32, LANES>;
var<workgroup> best_index: array<u32, LANES>;
var<workgroup> last: f32;

fn better(v: f32, i: u32, w: f32, j: u32) -> bool {
    return v > w || (v == w && i < j);
}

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
    for (var i = lid; i < MAX_TARGETS / 32u; i = i + LANES) {
        taken[i] = 0u;
    }
    workgroupBarrier();
    let inf = bitcast<f32>(info.inf);
    let rounds = min(info.m + 1u, t_count);
    for (var round = 0u; round < rounds; round = round + 1u) {
        var v = -inf;
        var vi = 0xffffffffu;
        for (var t = lid; t < t_count; t = t + LANES) {
            if ((taken[t / 32u] & (1u << (t % 32u))) == 0u) {
                let value = log_probs[b * t_count + t];
                if (better(value, t, v, vi)) {
                    v = value;
                    vi = t;
                }
            }
        }
        best_value[lid] = v;
        best_index[lid] = vi;
        workgroupBarrier();
        for (var s = LANES / 2u; s > 0u; s = s >> 1u) {
            if (lid < s && better(best_value[lid + s], best_index[lid + s], best_value[lid], best_index[lid])) {
                best_value[lid] = best_value[lid + s];
                best_index[lid] = best_index[lid + s];
            }
            workgroupBarrier();
        }
        if (lid == 0u) {
            let i = best_index[0];
            let value = best_value[0];
            if (round < info.m) {
                taken[i / 32u] = taken[i / 32u] | (1u << (i % 32u));
                let at = b * t_count + i;
                endpoints[2u * (b * info.m + round)] = targets[2u * at] + offsets[2u * at];
                endpoints[2u * (b * info.m + round) + 1u] = targets[2u * at + 1u] + offsets[2u * at + 1u];
                top[b * info.m + round] = value;
                chosen[b * info.m + round] = f32(i);
                last = value;
            } else {
                var gap = abs(last - value);
                if (gap != gap) {
                    gap = 0.0; // −∞ against −∞: a tie
                }
                margins[2u * b] = gap;
            }
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        if (t_count <= info.m) {
            margins[2u * b] = inf;
        }
        margins[2u * b + 1u] = inf;
    }
}
