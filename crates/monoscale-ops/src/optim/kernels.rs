//! One Adam step (Kingma & Ba 2015) over contiguous `f32` slices, in one pass and in place: per element
//! `m ← β₁m + (1 − β₁)g`, `v ← β₂v + (1 − β₂)g²`, `p ← p − lr·m·c / (√v + ε·√(1 − β₂ᵗ))` with
//! `c = √(1 − β₂ᵗ) / (1 − β₁ᵗ)`: burn's `Adam` (and PyTorch's) bias-corrected update, written
//! the same way so both give the same values.

use rayon::prelude::*;

/// The scalars of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamStep {
    /// Learning rate.
    pub lr: f64,
    /// Decay of the first moment.
    pub beta_1: f32,
    /// Decay of the second moment.
    pub beta_2: f32,
    /// Added to `√v` (scaled by the bias correction, as burn does).
    pub epsilon: f32,
    /// 1 for the first step.
    pub time: i32,
}

/// Elements per parallel work item (a quarter of a MiB per array).
const CHUNK: usize = 64 * 1024;

/// Updates the parameter and the first and second moments in place from the gradient. All
/// slices have one length.
pub fn adam_step(
    step: AdamStep,
    param: &mut [f32],
    grad: &[f32],
    moment_1: &mut [f32],
    moment_2: &mut [f32],
) {
    let bias_2 = (1.0 - step.beta_2.powi(step.time)).sqrt();
    let scalars = Scalars {
        beta_1: step.beta_1,
        beta_2: step.beta_2,
        factor: bias_2 / (1.0 - step.beta_1.powi(step.time)),
        epsilon: step.epsilon * bias_2,
        lr: step.lr as f32,
    };
    param
        .par_chunks_mut(CHUNK)
        .zip(grad.par_chunks(CHUNK))
        .zip(moment_1.par_chunks_mut(CHUNK))
        .zip(moment_2.par_chunks_mut(CHUNK))
        .for_each(|(((p, g), m), v)| update(scalars, g, [p, m, v]));
}

/// Per-step constants of the update.
#[derive(Debug, Clone, Copy)]
struct Scalars {
    beta_1: f32,
    beta_2: f32,
    factor: f32,
    epsilon: f32,
    lr: f32,
}

simd_kernel! {
    /// The element-wise update of one chunk: `[p, m, v]` in place from `g`.
    fn update(s: Scalars, g: &[f32], [p, m, v]: [&mut [f32]; 3]) {
        for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = *m * s.beta_1 + *g * (1.0 - s.beta_1);
            *v = *v * s.beta_2 + (*g * *g) * (1.0 - s.beta_2);
            let direction = (*m * s.factor) / (v.sqrt() + s.epsilon);
            *p -= direction * s.lr;
        }
    }
}
