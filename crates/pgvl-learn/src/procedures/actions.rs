//! The action targets of a policy head and how it is scored: discrete moves as classes, continuous
//! actions regressed; the checks of a head and of its hidden widths against the data.

use super::*;

/// The action targets of a policy head and how to score them.
#[derive(Debug, Clone)]
pub(crate) struct Actions {
    pub(crate) head: Head,
    /// Components of a `mixture` head.
    pub(crate) modes: usize,
    pub(crate) du: usize,
    pub(crate) stats: Stats,
    /// Whether actions are discrete (accuracy is then reported).
    pub(crate) discrete: bool,
}

/// The index of a discrete action (components in {-1, 0, 1}, the first most significant) among
/// the `3^du` outputs of a `joint` head.
pub(super) fn joint_index(u: &[f32]) -> usize {
    u.iter().fold(0, |i, &v| i * 3 + class_of(v))
}

/// The class (0, 1, 2) of a discrete action component -1, 0 or 1.
pub(super) fn class_of(v: f32) -> usize {
    (v.round().clamp(-1.0, 1.0) as i64 + 1) as usize
}

/// The first index of the largest value (NaN never wins).
pub(super) fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] || v[best].is_nan() {
            best = i;
        }
    }
    best
}

impl Actions {
    /// The targets of policy head `p` for `du` action components normalised by `stats`.
    pub(crate) fn new(p: &PolicyConfig, du: usize, stats: Stats, discrete: bool) -> Self {
        Self { head: p.head, modes: p.modes, du, stats, discrete }
    }

    /// Normalised targets `[B * du]`.
    pub(super) fn normalised(&self, u: &[f32]) -> Vec<f32> {
        u.iter().enumerate().map(|(i, &v)| self.stats.norm(i % self.du, v)).collect()
    }

    /// Eq. 1/4's loss for head outputs `out` `[B, outputs]` against raw actions `u` `[B * du]`:
    /// squared error on normalised actions (regression), the sum over action components of the
    /// 3-way cross-entropy (classification), the cross-entropy of the whole move (joint), or the
    /// mixture's negative log-likelihood of the normalised action (mixture).
    pub(crate) fn loss(&self, out: Tensor<2>, u: &[f32], device: &Device) -> Tensor<1> {
        let (b, du) = (u.len() / self.du, self.du);
        match self.head {
            Head::Regression => {
                let diff = out - tensor2(self.normalised(u), b, du, device);
                (diff.clone() * diff).sum_dim(1).mean()
            }
            Head::Classification => {
                let mut onehot = vec![0f32; b * du * 3];
                for (i, &v) in u.iter().enumerate() {
                    onehot[i * 3 + class_of(v)] = 1.0;
                }
                let t: Tensor<3> = Tensor::from_data(TensorData::new(onehot, [b, du, 3]), device);
                let logp = log_softmax(out.reshape([b, du, 3]), 2); // [B, du, 3]
                (logp * t).sum().neg().div_scalar(b as f32)
            }
            Head::Joint => {
                let n = Head::Joint.outputs(du, 0);
                let mut onehot = vec![0f32; b * n];
                for (r, row) in u.chunks(du).enumerate() {
                    onehot[r * n + joint_index(row)] = 1.0;
                }
                let logp = log_softmax(out, 1); // [B, 3^du]
                (logp * tensor2(onehot, b, n, device)).sum().neg().div_scalar(b as f32)
            }
            Head::Mixture => {
                let k = self.modes;
                let t: Tensor<3> = Tensor::from_data(TensorData::new(self.normalised(u), [b, 1, du]), device);
                let logits = out.clone().slice([0..b, 0..k]); // [B, K]
                let mean = out.clone().slice([0..b, k..k + k * du]).reshape([b, k, du]); // [B, K, du]
                let raw = out.slice([0..b, k + k * du..k * (1 + 2 * du)]).reshape([b, k, du]);
                let std = softplus(raw, 1.0).add_scalar(MIN_STD); // [B, K, du]
                let z = (t.repeat_dim(1, k) - mean) / std.clone(); // [B, K, du]
                // −log N(u; mean, std) of each component, less its constant du·ln(2π)/2: [B, K].
                let nll = ((z.clone() * z).mul_scalar(0.5) + std.log()).sum_dim(2).reshape([b, k]);
                let a = log_softmax(logits, 1) - nll; // log π_k + log N_k (+ const): [B, K]
                let top = a.clone().max_dim(1).detach(); // [B, 1]
                let lse = (a - top.clone()).exp().sum_dim(1).log() + top; // log p(u) (+ const): [B, 1]
                let half_log_2pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
                lse.mean().neg().add_scalar(du as f32 * half_log_2pi)
            }
        }
    }

    /// The actions the head outputs `out` `[B, outputs]` stand for: `[B * du]`, raw units (the
    /// mixture: the mean of each row's most likely component).
    pub(crate) fn decode(&self, out: Tensor<2>) -> Vec<f32> {
        let [b, width] = out.dims();
        let du = self.du;
        if self.head == Head::Classification {
            let idx = out.reshape([b, du, 3]).argmax(2); // [B, du, 1]
            let v: Vec<i64> = idx.into_data().convert::<i64>().try_to_vec::<i64>().expect("int");
            return v.into_iter().map(|k| k as f32 - 1.0).collect();
        }
        let v: Vec<f32> = out.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32");
        let denorm = |i: usize, x: f32| self.stats.denorm(i % du, x);
        match self.head {
            Head::Regression => v.iter().enumerate().map(|(i, &x)| denorm(i, x)).collect(),
            Head::Classification => unreachable!("decoded above"),
            Head::Joint => {
                let mut u = Vec::with_capacity(b * du);
                for row in v.chunks(width.max(1)) {
                    let i = argmax(row);
                    u.extend((0..du).map(|d| ((i / 3usize.pow((du - 1 - d) as u32)) % 3) as f32 - 1.0));
                }
                u
            }
            Head::Mixture => {
                let k = self.modes;
                let mut u = Vec::with_capacity(b * du);
                for row in v.chunks(width.max(1)) {
                    let best = argmax(&row[..k]);
                    u.extend((0..du).map(|d| denorm(d, row[k + best * du + d])));
                }
                u
            }
        }
    }

    /// How many of the `B` rows have every component right (discrete actions only).
    pub(crate) fn correct(&self, out: Tensor<2>, u: &[f32]) -> Option<usize> {
        if !self.discrete {
            return None;
        }
        let pred = self.decode(out);
        Some(
            pred.chunks(self.du)
                .zip(u.chunks(self.du))
                .filter(|(p, t)| p.iter().zip(*t).all(|(a, b)| a.round() == b.round()))
                .count(),
        )
    }
}

pub(super) fn invalid(field: &str, value: impl ToString, expected: &str) -> LearnError {
    LearnError::InvalidConfig { field: field.into(), value: value.to_string(), expected: expected.into() }
}

/// Checks policy head `p` (at config key `field`, e.g. `policy.head`) against the actions.
pub(super) fn check_head(p: &PolicyConfig, du: usize, discrete_actions: bool, field: &str) -> Result<()> {
    let hidden = field.rsplit_once('.').map_or("hidden".to_string(), |(pre, _)| format!("{pre}.hidden"));
    check_widths(&hidden, &p.hidden)?;
    let discrete_only = match p.head {
        Head::Classification => Some("classification"),
        Head::Joint => Some("joint"),
        Head::Regression | Head::Mixture => None,
    };
    if let Some(name) = discrete_only
        && !discrete_actions
    {
        return Err(invalid(
            field,
            format!("\"{name}\""),
            &format!("\"regression\" or \"mixture\": the {name} head needs discrete actions"),
        ));
    }
    if p.head == Head::Joint && du > MAX_JOINT_COMPONENTS {
        return Err(invalid(
            field,
            "\"joint\"",
            &format!("a head with at most {MAX_JOINT_COMPONENTS} action components (the actions have {du})"),
        ));
    }
    if p.head == Head::Mixture && !(1..=MAX_MODES).contains(&p.modes) {
        let modes = field.rsplit_once('.').map_or("modes".to_string(), |(pre, _)| format!("{pre}.modes"));
        return Err(invalid(&modes, p.modes, &format!("1 to {MAX_MODES} mixture components")));
    }
    Ok(())
}

/// Refuses a hidden layer of no units (`field`, e.g. `policy.hidden`): it could not train.
pub(super) fn check_widths(field: &str, widths: &[usize]) -> Result<()> {
    if widths.contains(&0) {
        return Err(invalid(field, format!("{widths:?}"), "hidden layer widths of at least 1"));
    }
    Ok(())
}

/// The action statistics a policy head trains against: the training rows' for a head that
/// normalises actions, the identity for one that reads {-1, 0, 1}.
pub(super) fn action_stats(head: Head, u: &[f32], du: usize, rows: &[usize]) -> Stats {
    if head.normalises_actions() { Stats::of(u, du, rows) } else { Stats::identity(du) }
}
