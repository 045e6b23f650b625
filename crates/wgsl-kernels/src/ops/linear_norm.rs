//! `linear_norm.wgsl`: `act(LN(x · W + b [+ add]))` per row — an MLP's hidden layer,
//! and the residual layer norm of the attention layers. CPU reference:
//! `prospect_core::cpu::ops::{linear, layer_norm}`.

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::ops::LinearOptions;
use crate::params::{LinearAt, MlpAt, NormAt};
use crate::tensor::GpuTensor;

#[derive(Clone, Copy)]
pub struct NormOptions<'a> {
    pub relu: bool,
    pub bias: bool,
    /// (tensor, rows sharing one added row, stride, offset): row r adds
    /// `add[(r / rows) · stride + offset + c]`.
    pub add: Option<(&'a GpuTensor, usize, usize, usize)>,
    /// Rows whose mask is 0 are written as zero.
    pub mask: Option<&'a GpuTensor>,
}

impl Default for NormOptions<'_> {
    fn default() -> Self {
        NormOptions {
            relu: true,
            bias: true,
            add: None,
            mask: None,
        }
    }
}

impl GpuBackend {
    pub fn linear_norm(
        &self,
        weights: &GpuTensor,
        x: &GpuTensor,
        l: LinearAt,
        norm: NormAt,
        shape: &[usize],
        o: NormOptions,
    ) -> Result<GpuTensor, GpuError> {
        let (rows, out) = self.output_of("linear_norm", x, l, shape)?;
        let (add, add_rows, add_stride, add_offset) = match o.add {
            Some((t, rows, stride, offset)) => (t, rows.max(1), stride, offset),
            None => (&self.dummy, 1, 0, 0),
        };
        let info = [
            rows as u32,
            l.in_dim,
            l.out_dim,
            u32::from(o.relu),
            l.w,
            l.b,
            u32::from(o.bias),
            norm.gamma,
            norm.beta,
            u32::from(o.add.is_some()),
            add_rows as u32,
            add_stride as u32,
            add_offset as u32,
            u32::from(o.mask.is_some()),
        ];
        let mask = o.mask.unwrap_or(&self.dummy);
        // Sixteen rows per workgroup (ROWS in the kernel).
        self.dispatch(self.kernels.get("linear_norm"), &info, &[x, weights, add, mask, &out], rows.div_ceil(16) as u64)?;
        Ok(out)
    }

    /// An MLP over rows `[shared ; row]`: `shared` (`[B, h]`, one per batch row) times
    /// the first rows of the input weight once, each of the `per_shared` rows of width
    /// `width` times the rest → `[B · per_shared, out]`.
    pub(crate) fn split_mlp(
        &self,
        weights: &GpuTensor,
        mlp: &MlpAt,
        shared: &GpuTensor,
        rows: &GpuTensor,
        per_shared: usize,
        width: usize,
    ) -> Result<GpuTensor, GpuError> {
        let b = shared.batch();
        let h = mlp.input.out_dim as usize;
        let split = shared.len / b.max(1);
        let first = mlp.input.rows(0, split as u32);
        let rest = mlp.input.rows(split as u32, (split + width) as u32);
        let base = self.linear(weights, shared, first, &[b, h], LinearOptions::default())?;
        let hidden = self.linear_norm(
            weights,
            rows,
            rest,
            mlp.norm,
            &[b * per_shared, h],
            NormOptions {
                bias: false,
                add: Some((&base, per_shared, h, 0)),
                ..NormOptions::default()
            },
        )?;
        self.linear(weights, &hidden, mlp.output, &[b * per_shared, mlp.output.out_dim as usize], LinearOptions::default())
    }
}
