//! One Adam step of one parameter tensor in a single pass over its values: the moments and the
//! parameter updated in place, in parallel over fixed chunks. Every value goes through exactly
//! the f32 operations of burn's `Adam` (`burn::optim::AdaptiveMomentum`), in the same order, so
//! the results are the same bits as burn's and on any thread count; burn's runs as thirteen
//! element-wise tensor operations on one thread, each allocating its output.

use rayon::prelude::*;

/// Values per unit of parallel work: most parameter tensors are a few thousand values, and a
/// tensor of one chunk runs on one thread.
const CHUNK: usize = 1 << 12;

/// The constants of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Step {
    /// β₁.
    pub(crate) beta_1: f32,
    /// β₂.
    pub(crate) beta_2: f32,
    /// ε.
    pub(crate) epsilon: f32,
    /// The step's number, 1 for the first.
    pub(crate) time: usize,
    /// The learning rate.
    pub(crate) lr: f32,
}

/// `param`, `m1` and `m2` after one step with gradient `grad`; on the first step (`time == 1`)
/// the moments' old values are not read.
pub(crate) fn update(s: &Step, param: &mut [f32], grad: &[f32], m1: &mut [f32], m2: &mut [f32]) {
    let n = param.len();
    assert!(grad.len() == n && m1.len() == n && m2.len() == n, "equal lengths");
    let (b1, b2) = (s.beta_1, s.beta_2);
    let (f1, f2) = (1.0 - b1, 1.0 - b2);
    let t = s.time as i32;
    let bc2 = (1.0 - b2.powi(t)).sqrt();
    let factor = bc2 / (1.0 - b1.powi(t));
    let eps = s.epsilon * bc2;
    let k = Consts { b1, b2, f1, f2, factor, eps, lr: s.lr };
    let first = s.time <= 1;
    param
        .par_chunks_mut(CHUNK)
        .zip(grad.par_chunks(CHUNK))
        .zip(m1.par_chunks_mut(CHUNK).zip(m2.par_chunks_mut(CHUNK)))
        .for_each(|((p, g), (m1, m2))| chunk(&k, first, p, g, m1, m2));
}

/// What every value of a step uses.
struct Consts {
    b1: f32,
    b2: f32,
    f1: f32,
    f2: f32,
    factor: f32,
    eps: f32,
    lr: f32,
}

/// One chunk, with the AVX2 lanes where the CPU has them (the same IEEE operations either way:
/// no fused multiply-add, so the same bits).
fn chunk(k: &Consts, first: bool, p: &mut [f32], g: &[f32], m1: &mut [f32], m2: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn fast(k: &Consts, first: bool, p: &mut [f32], g: &[f32], m1: &mut [f32], m2: &mut [f32]) {
            values(k, first, p, g, m1, m2)
        }
        if super::simd::has_avx2_fma() {
            // SAFETY: the CPU has the feature `fast` is compiled for.
            return unsafe { fast(k, first, p, g, m1, m2) };
        }
    }
    values(k, first, p, g, m1, m2)
}

#[inline(always)]
fn values(k: &Consts, first: bool, p: &mut [f32], g: &[f32], m1: &mut [f32], m2: &mut [f32]) {
    let n = p.len().min(g.len()).min(m1.len()).min(m2.len());
    let (p, g, m1, m2) = (&mut p[..n], &g[..n], &mut m1[..n], &mut m2[..n]);
    if first {
        for i in 0..n {
            let (a, b) = (g[i] * k.f1, (g[i] * g[i]) * k.f2);
            m1[i] = a;
            m2[i] = b;
            p[i] -= ((a * k.factor) / (b.sqrt() + k.eps)) * k.lr;
        }
    } else {
        for i in 0..n {
            let a = m1[i] * k.b1 + g[i] * k.f1;
            let b = m2[i] * k.b2 + (g[i] * g[i]) * k.f2;
            m1[i] = a;
            m2[i] = b;
            p[i] -= ((a * k.factor) / (b.sqrt() + k.eps)) * k.lr;
        }
    }
}
