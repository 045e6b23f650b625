// The junction's rule of every candidate pair (i, j), which ψ reads with
// `pair_rule`: the flags of the table entry of the links of the two candidates'
// targets, [i's link gives way to j's, j's gives way to i's]; 0 for a candidate whose
// target has no link. CPU reference: core's `pair_rule_flags`. One invocation per pair;
// pair (i, j) at i·N + j.

struct Info {
    pairs: u32,   // B · N · N
    n: u32,
    targets: u32, // T
    links_a: u32, // L_A
    links_b: u32, // L_B
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> info: Info;
@group(0) @binding(1) var<storage, read> targets_a: array<f32>; // [B, N]: A's candidates' targets
@group(0) @binding(2) var<storage, read> targets_b: array<f32>; // [B, N]
@group(0) @binding(3) var<storage, read> links_a: array<f32>;   // [B, T]: each target's link, −1 none
@group(0) @binding(4) var<storage, read> links_b: array<f32>;   // [B, T]
@group(0) @binding(5) var<storage, read> table: array<f32>;     // [B, L_A, L_B, 2]
@group(0) @binding(6) var<storage, read_write> flags: array<f32>; // [B · N · N, 2]

// The link slot of a candidate's target, or −1.
fn link_of(target_index: f32, links: u32, b: u32, is_a: bool) -> i32 {
    if (!(target_index >= 0.0) || target_index >= f32(info.targets)) {
        return -1;
    }
    let at = b * info.targets + u32(target_index);
    var slot = 0.0;
    if (is_a) {
        slot = links_a[at];
    } else {
        slot = links_b[at];
    }
    if (!(slot >= 0.0) || slot >= f32(links)) {
        return -1;
    }
    return i32(slot);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let p = gid.x + gid.y * groups.x * 64u;
    if (p >= info.pairs) {
        return;
    }
    let nn = info.n * info.n;
    let b = p / nn;
    let i = (p % nn) / info.n;
    let j = p % info.n;
    let k = link_of(targets_a[b * info.n + i], info.links_a, b, true);
    let l = link_of(targets_b[b * info.n + j], info.links_b, b, false);
    var gives = 0.0;
    var has = 0.0;
    if (k >= 0 && l >= 0) {
        let at = ((b * info.links_a + u32(k)) * info.links_b + u32(l)) * 2u;
        gives = table[at];
        has = table[at + 1u];
    }
    flags[2u * p] = gives;
    flags[2u * p + 1u] = has;
}
