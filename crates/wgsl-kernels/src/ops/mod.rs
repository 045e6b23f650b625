//! One module per kernel: the thin Rust caller of one `.wgsl` file in `kernels/`. Each
//! builds its kernel's info block, binds its buffers and sizes its dispatch; the
//! pipelines are compiled once per device in [`Kernels`].

pub mod attention;
pub mod gru;
pub mod joint_keys;
pub mod linear;
pub mod linear_norm;
pub mod motion;
pub mod move_points;
pub mod pair;
pub mod score_rows;
pub mod select_candidates;
pub mod subgraph_layer;
pub mod target_outputs;
pub mod top_m;

pub use linear::LinearOptions;
pub use linear_norm::NormOptions;

use crate::context::GpuContext;

/// A compiled kernel and its bind-group layout.
pub struct Kernel {
    pub name: &'static str,
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
}

impl Kernel {
    fn new(ctx: &GpuContext, name: &'static str, source: &str) -> Kernel {
        let pipeline = ctx.pipeline(name, source);
        let layout = pipeline.get_bind_group_layout(0);
        Kernel { name, pipeline, layout }
    }
}

/// Every kernel's WGSL source, by name: what [`Kernels`] compiles, and what the
/// tests check against the WebGPU limits.
pub const SOURCES: [(&str, &str); 16] = [
    ("linear", include_str!("../kernels/linear.wgsl")),
    ("linear_norm", concat!(include_str!("../kernels/shared/row_norm.wgsl"), include_str!("../kernels/linear_norm.wgsl"))),
    ("subgraph_layer", concat!(include_str!("../kernels/shared/row_norm.wgsl"), include_str!("../kernels/subgraph_layer.wgsl"))),
    ("attention", include_str!("../kernels/attention.wgsl")),
    ("target_outputs", include_str!("../kernels/target_outputs.wgsl")),
    ("top_m", include_str!("../kernels/top_m.wgsl")),
    ("motion", include_str!("../kernels/motion.wgsl")),
    ("score_rows", include_str!("../kernels/score_rows.wgsl")),
    ("select_candidates", include_str!("../kernels/select_candidates.wgsl")),
    ("move_points", include_str!("../kernels/move_points.wgsl")),
    ("gru", include_str!("../kernels/gru.wgsl")),
    ("joint_keys", include_str!("../kernels/joint_keys.wgsl")),
    ("pair_sides", include_str!("../kernels/pair_sides.wgsl")),
    ("pair_scores", include_str!("../kernels/pair_scores.wgsl")),
    ("pair_inputs", include_str!("../kernels/pair_inputs.wgsl")),
    ("pair_rule", include_str!("../kernels/pair_rule.wgsl")),
];

/// Every pipeline, compiled once per device.
pub struct Kernels {
    kernels: Vec<Kernel>,
}

impl Kernels {
    pub fn new(ctx: &GpuContext) -> Kernels {
        Kernels {
            kernels: SOURCES.iter().map(|(name, source)| Kernel::new(ctx, name, source)).collect(),
        }
    }

    pub fn get(&self, name: &str) -> &Kernel {
        // Callers name kernels of SOURCES only.
        self.kernels
            .iter()
            .find(|k| k.name == name)
            .expect("every kernel name is in SOURCES")
    }
}

/// Workgroups for one invocation per item with 64-wide workgroups.
pub(crate) fn threads(items: usize) -> u64 {
    items.div_ceil(64) as u64
}
