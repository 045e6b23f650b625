//! Reference implementations of the forward pass's ops, over row-major `f32` slices.

/// Element-wise function applied after an affine map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Relu,
}

impl Activation {
    #[inline]
    pub fn apply(self, v: f32) -> f32 {
        match self {
            Activation::Identity => v,
            Activation::Relu => v.max(0.0),
        }
    }
}

/// `y = act(x · W + b)` for `rows` input rows.
///
/// `x` is `[rows, in_dim]`, `weight` is `[in_dim, out_dim]` (burn's `Linear` layout),
/// `bias` is `[out_dim]`; returns `[rows, out_dim]`. Accumulates in `f32` in input
/// order, the order the GPU kernel uses too.
pub fn linear(
    x: &[f32],
    rows: usize,
    in_dim: usize,
    weight: &[f32],
    bias: &[f32],
    out_dim: usize,
    activation: Activation,
) -> Vec<f32> {
    assert_eq!(x.len(), rows * in_dim, "x must be [rows, in_dim]");
    assert_eq!(
        weight.len(),
        in_dim * out_dim,
        "weight must be [in_dim, out_dim]"
    );
    assert_eq!(bias.len(), out_dim, "bias must be [out_dim]");
    let mut y = vec![0.0f32; rows * out_dim];
    for r in 0..rows {
        let xr = &x[r * in_dim..(r + 1) * in_dim];
        let yr = &mut y[r * out_dim..(r + 1) * out_dim];
        yr.copy_from_slice(bias);
        for (k, &xv) in xr.iter().enumerate() {
            let wk = &weight[k * out_dim..(k + 1) * out_dim];
            for (yo, &w) in yr.iter_mut().zip(wk) {
                *yo += xv * w;
            }
        }
        for yo in yr.iter_mut() {
            *yo = activation.apply(*yo);
        }
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_by_hand() {
        // x = [[1, 2]], W = [[1, -1, 0], [2, 0, 1]], b = [0.5, 0, -3]
        let y = linear(
            &[1.0, 2.0],
            1,
            2,
            &[1.0, -1.0, 0.0, 2.0, 0.0, 1.0],
            &[0.5, 0.0, -3.0],
            3,
            Activation::Identity,
        );
        assert_eq!(y, vec![5.5, -1.0, -1.0]);
        let y = linear(
            &[1.0, 2.0],
            1,
            2,
            &[1.0, -1.0, 0.0, 2.0, 0.0, 1.0],
            &[0.5, 0.0, -3.0],
            3,
            Activation::Relu,
        );
        assert_eq!(y, vec![5.5, 0.0, 0.0]);
    }

    #[test]
    fn linear_with_no_rows_is_empty() {
        assert!(linear(&[], 0, 4, &[0.0; 8], &[0.0; 2], 2, Activation::Relu).is_empty());
    }
}
