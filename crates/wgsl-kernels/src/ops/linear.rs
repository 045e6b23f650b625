//! `linear.wgsl`: `y = act(x · W + b [+ add])`. CPU reference:
//! `prospect_core::cpu::ops::linear`.

use crate::backend::GpuBackend;
use crate::context::GpuError;
use crate::params::LinearAt;
use crate::tensor::GpuTensor;

#[derive(Clone, Copy)]
pub struct LinearOptions<'a> {
    pub relu: bool,
    pub bias: bool,
    /// Added to output row r: `add[r · stride + offset + o]`.
    pub add: Option<(&'a GpuTensor, usize, usize)>,
}

impl Default for LinearOptions<'_> {
    fn default() -> Self {
        LinearOptions {
            relu: false,
            bias: true,
            add: None,
        }
    }
}

impl GpuBackend {
    /// `x · W + b` for every row of `x` into a new tensor of `shape`; `W` and `b` sit in
    /// `weights` where `l` says.
    pub fn linear(&self, weights: &GpuTensor, x: &GpuTensor, l: LinearAt, shape: &[usize], o: LinearOptions) -> Result<GpuTensor, GpuError> {
        let (rows, out) = self.output_of("linear", x, l, shape)?;
        self.linear_into(weights, x, l, &out, rows.max(1), rows.max(1), 0, o)?;
        Ok(out)
    }

    /// `x · W + b` into rows of `out`: input row r of batch row r / in_rows lands at
    /// out row (r / in_rows) · out_rows + offset + r % in_rows.
    #[allow(clippy::too_many_arguments)]
    pub fn linear_into(
        &self,
        weights: &GpuTensor,
        x: &GpuTensor,
        l: LinearAt,
        out: &GpuTensor,
        in_rows: usize,
        out_rows: usize,
        offset: usize,
        o: LinearOptions,
    ) -> Result<(), GpuError> {
        let rows = rows_of(x, l)?;
        if rows == 0 || l.out_dim == 0 {
            return Ok(());
        }
        let batches = rows.div_ceil(in_rows);
        if batches * out_rows * l.out_dim as usize > out.len || offset + in_rows > out_rows {
            return Err(GpuError::Shape {
                op: "linear",
                message: format!("{rows} rows do not fit an output of {} values", out.len),
            });
        }
        let (add, add_stride, add_offset) = match o.add {
            Some((t, stride, offset)) => (t, stride, offset),
            None => (&self.dummy, 0, 0),
        };
        let info = [
            rows as u32,
            l.in_dim,
            l.out_dim,
            u32::from(o.relu),
            l.w,
            l.b,
            u32::from(o.bias),
            u32::from(o.add.is_some()),
            in_rows as u32,
            out_rows as u32,
            offset as u32,
            add_stride as u32,
            add_offset as u32,
        ];
        let y = (rows as u32).min(65_535);
        let z = (rows as u32).div_ceil(y);
        self.dispatch_grid(
            self.kernels.get("linear"),
            &info,
            &[x, weights, add, out],
            [l.out_dim.div_ceil(64), y, z],
        )
    }
}

impl GpuBackend {
    /// The rows of `x` for layer `l`, and a new output tensor of `shape` that holds
    /// exactly their outputs.
    pub(crate) fn output_of(&self, op: &'static str, x: &GpuTensor, l: LinearAt, shape: &[usize]) -> Result<(usize, GpuTensor), GpuError> {
        let rows = rows_of(x, l)?;
        let out = self.empty(shape)?;
        if out.len != rows * l.out_dim as usize {
            return Err(GpuError::Shape {
                op,
                message: format!("{rows} rows of {} outputs into shape {shape:?}", l.out_dim),
            });
        }
        Ok((rows, out))
    }
}

pub(crate) fn rows_of(x: &GpuTensor, l: LinearAt) -> Result<usize, GpuError> {
    let width = l.in_dim as usize;
    if width == 0 || x.len % width != 0 {
        return Err(GpuError::Shape {
            op: "linear",
            message: format!("{} values are not rows of {width}", x.len),
        });
    }
    Ok(x.len / width)
}
