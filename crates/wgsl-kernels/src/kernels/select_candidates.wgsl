// Duplicate rejection of one agent's M trajectories to N, one workgroup per agent,
// exactly as core's `select_distinct` decides (docs/inference.md): items ranked by
// score logit (descending, index ascending); a pass keeps the next item whose
// max-over-time distance to every kept one exceeds the threshold; a pass that keeps
// too few multiplies the threshold by the decay; below a millimetre the best remaining
// items fill up. The margins of the decisions are those core records: every distance
// compared against its threshold (in kept order, up to the first that fails) and the
// score order among the items the passes reached. Distances to the kept items are
// computed in parallel; the decisions are made by one invocation.
// Outputs: the N trajectories in metres, their probabilities (softmax over the M,
// renormalised over the N) and the margins.

const LANES: u32 = 64u;
const MAX_M: u32 = 256u;

struct Info {
    agents: u32,
    m: u32,
    n: u32,
    steps: u32, // F
    threshold: f32,
    decay: f32,
    scale: f32,
    inf: u32, // bits of +∞
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> trajectories: array<f32>; // [B, M, F, 2], scaled
@group(0) @binding(2) var<storage, read> logits: array<f32>;       // [B, M]
@group(0) @binding(3) var<storage, read_write> chosen: array<f32>; // [B, N, F, 2], metres
@group(0) @binding(4) var<storage, read_write> probs: array<f32>;  // [B, N]
@group(0) @binding(5) var<storage, read_write> margins: array<f32>; // [B, 2]
@group(0) @binding(6) var<storage, read> targets: array<f32>;        // [B, M]: each one's target
@group(0) @binding(7) var<storage, read_write> kept_targets: array<f32>; // [B, N]

var<workgroup> order: array<u32, MAX_M>;
var<workgroup> kept: array<u32, MAX_M>;
var<workgroup> is_kept: array<u32, MAX_M>;
var<workgroup> dist: array<f32, MAX_M>;
var<workgroup> count: u32;
var<workgroup> current: u32;
var<workgroup> skip: u32;
var<workgroup> threshold: f32;
var<workgroup> reached: u32;
var<workgroup> distance_margin: f32;

fn nan_low_min(a: f32, b: f32) -> f32 {
    if (a != a || b != b) {
        return 0.0;
    }
    return min(a, b);
}

fn distance(b: u32, p: u32, q: u32) -> f32 {
    let per = 2u * info.steps;
    let base = b * info.m * per;
    var worst = 0.0;
    for (var i = 0u; i < per; i = i + 2u) {
        let dx = trajectories[base + p * per + i] * info.scale - trajectories[base + q * per + i] * info.scale;
        let dy = trajectories[base + p * per + i + 1u] * info.scale - trajectories[base + q * per + i + 1u] * info.scale;
        worst = max(worst, dx * dx + dy * dy);
    }
    return sqrt(worst);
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
    let m = info.m;
    let want = min(info.n, m);
    let inf = bitcast<f32>(info.inf);
    // Ranks: how many items come before each one.
    for (var i = lid; i < m; i = i + LANES) {
        let li = logits[b * m + i];
        var rank = 0u;
        for (var j = 0u; j < m; j = j + 1u) {
            let lj = logits[b * m + j];
            if (lj > li || (lj == li && j < i)) {
                rank = rank + 1u;
            }
        }
        order[rank] = i;
        is_kept[i] = 0u;
    }
    if (lid == 0u) {
        count = 0u;
        threshold = info.threshold;
        reached = 0u;
        distance_margin = inf;
    }
    workgroupBarrier();
    loop {
        let cnt = workgroupUniformLoad(&count);
        let thr = workgroupUniformLoad(&threshold);
        if (cnt >= want || thr < 1e-3) {
            break;
        }
        for (var position = 0u; position < m; position = position + 1u) {
            let before = workgroupUniformLoad(&count);
            if (before == want) {
                break;
            }
            if (lid == 0u) {
                let p = order[position];
                current = p;
                skip = is_kept[p];
                reached = max(reached, position + 1u);
            }
            let already = workgroupUniformLoad(&skip);
            if (already == 1u) {
                continue;
            }
            let p = workgroupUniformLoad(&current);
            for (var k = lid; k < before; k = k + LANES) {
                dist[k] = distance(b, p, kept[k]);
            }
            workgroupBarrier();
            if (lid == 0u) {
                var separated = true;
                for (var k = 0u; k < before; k = k + 1u) {
                    let d = dist[k];
                    distance_margin = nan_low_min(distance_margin, abs(d - thr));
                    if (!(d > thr)) {
                        separated = false;
                        break;
                    }
                }
                if (separated) {
                    kept[before] = p;
                    is_kept[p] = 1u;
                    count = before + 1u;
                }
            }
            workgroupBarrier();
        }
        if (lid == 0u) {
            threshold = thr * clamp(info.decay, 0.0, 0.99);
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        // Fill up by score; then the score order among the items reached.
        for (var position = 0u; position < m; position = position + 1u) {
            if (count == want) {
                break;
            }
            reached = max(reached, position + 1u);
            let p = order[position];
            if (is_kept[p] == 0u) {
                kept[count] = p;
                is_kept[p] = 1u;
                count = count + 1u;
            }
        }
        var score_margin = inf;
        let end = min(reached + 1u, m);
        for (var i = 0u; i + 1u < end; i = i + 1u) {
            score_margin = nan_low_min(score_margin, abs(logits[b * m + order[i]] - logits[b * m + order[i + 1u]]));
        }
        margins[2u * b] = score_margin;
        margins[2u * b + 1u] = distance_margin;
        // Softmax over the M, renormalised over the kept N.
        var top = -3.0e38;
        for (var i = 0u; i < m; i = i + 1u) {
            top = max(top, logits[b * m + i]);
        }
        var sum = 0.0;
        for (var i = 0u; i < m; i = i + 1u) {
            sum = sum + exp(logits[b * m + i] - top);
        }
        var total = 0.0;
        for (var k = 0u; k < want; k = k + 1u) {
            total = total + exp(logits[b * m + kept[k]] - top) / sum;
        }
        total = max(total, 1.17549435e-38);
        for (var k = 0u; k < want; k = k + 1u) {
            probs[b * info.n + k] = exp(logits[b * m + kept[k]] - top) / sum / total;
            kept_targets[b * info.n + k] = targets[b * m + kept[k]];
        }
    }
    workgroupBarrier();
    let per = 2u * info.steps;
    for (var i = lid; i < want * per; i = i + LANES) {
        let k = i / per;
        chosen[(b * info.n + k) * per + i % per] = trajectories[(b * m + kept[k]) * per + i % per] * info.scale;
    }
}
