// Shared by the kernels that layer-normalise rows held in workgroup memory
// (`linear_norm`, `subgraph_layer`): the rows' pre-activations and their statistics.

var<workgroup> pre: array<f32, 2048>; // rows × width, at most 16 × 128
var<workgroup> stats: array<f32, 32>; // per row: mean, 1/σ

// One invocation per row takes the mean and the biased variance of its `width`
// values (ε = 1e-5, as burn's LayerNorm).
fn row_stats(lid: u32, rows: u32, width: u32) {
    if (lid < rows) {
        var sum = 0.0;
        for (var c = 0u; c < width; c = c + 1u) {
            sum = sum + pre[lid * width + c];
        }
        let mean = sum / f32(width);
        var squares = 0.0;
        for (var c = 0u; c < width; c = c + 1u) {
            let t = pre[lid * width + c] - mean;
            squares = squares + t * t;
        }
        stats[2u * lid] = mean;
        stats[2u * lid + 1u] = 1.0 / sqrt(squares / f32(width) + 1e-5);
    }
}

