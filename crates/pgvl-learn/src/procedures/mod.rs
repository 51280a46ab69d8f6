//! The training procedures: Eq. 1 (π_mp on `D_plan`), Eq. 2 (the autoencoder on `D_auto`),
//! Eq. 4 (π_img on `D_demo` in the six variants of Fig. 2), the two baselines of Section III,
//! and Algorithm 1 as one function.

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::tensor::activation::{log_softmax, softplus};
use burn::tensor::{Device, Tensor, TensorData};
use pgvl_world::{SplitMix64, derive_seed};
use serde::{Deserialize, Serialize};

use crate::architecture::{Architecture, Dims};
use crate::checkpoint::{CheckpointConfig, write_json};
use crate::fit::{Part, Saver, StageDir, Task, fit};
use crate::nn::{
    Autoencoder, Decoder, Encoder, EncoderConfig, EnvDecoder, Head, ImageBc, LatentMap, MAX_JOINT_COMPONENTS,
    MAX_MODES, MIN_STD, Mlp, PolicyConfig, PolicyNet, SetConfig, SlotLayout, Visuomotor,
};
use crate::size::{Cost, check_fits};
use crate::weights::{Named, NamedTensor, WeightMap};
use crate::{
    Checkpoint, CheckpointKind, EpisodeSet, FitConfig, ImageSet, LearnError, Normalization, Result, Stats,
    TrainProgress,
};

mod actions;
mod algorithm;
mod autoencoder;
mod baselines;
mod bench_tasks;
mod image;
mod policy;
mod stage;
mod visuomotor;

pub(crate) use actions::*;
pub use algorithm::{Algorithm1Config, pgvl_algorithm_1};
pub(crate) use bench_tasks::bench_demo_task;
pub(crate) use image::*;
pub(crate) use stage::*;

pub(crate) use autoencoder::bench_auto_task;
pub use autoencoder::{AutoencoderTrainConfig, train_autoencoder};
pub use baselines::{BaselineTrainConfig, train_env_decoder, train_image_bc};
pub(crate) use policy::bench_policy_task;
pub use policy::{PolicyTrainConfig, train_policy};
pub use visuomotor::{Variant, VisuomotorTrainConfig, train_visuomotor};

// --- batches -----------------------------------------------------------------------------------

/// Rows of a `[N, dim]` matrix, normalised by `stats`: `[B * dim]`.
fn gather(src: &[f32], dim: usize, rows: &[usize], stats: &Stats) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * dim);
    for &r in rows {
        for d in 0..dim {
            out.push(stats.norm(d, src[r * dim + d]));
        }
    }
    out
}

fn tensor2(v: Vec<f32>, b: usize, d: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [b, d]), device)
}

/// Images of `rows` as `[B, 1, H, W]` floats in [0, 1], converted in parallel over the rows.
fn images(src: &[u8], (h, w): (usize, usize), rows: &[usize], device: &Device) -> Tensor<4> {
    let hw = h * w;
    let mut v = Vec::new();
    crate::cpu::par_filled(&mut v, rows.len() * hw, hw, |k, out| {
        let r = rows[k];
        for (o, &p) in out.iter_mut().zip(&src[r * hw..(r + 1) * hw]) {
            *o = f32::from(p) / 255.0;
        }
    });
    Tensor::from_data(TensorData::new(v, [rows.len(), 1, h, w]), device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::optim::GradientsParams;

    fn net(device: &Device) -> Visuomotor {
        let mut rng = SplitMix64::new(1);
        let ecfg = EncoderConfig { channels: vec![2, 2], latent: 4 };
        Visuomotor {
            encoder: Encoder::new(&ecfg, 8, 8, &mut rng, device).unwrap(),
            latent: LatentMap::new(4, &[4], 2, &mut rng, device),
            policy: PolicyNet::new(
                &PolicyConfig { hidden: vec![4], head: Head::Regression, ..PolicyConfig::default() },
                2,
                2,
                2,
                SlotLayout::default(),
                &mut rng,
                device,
            )
            .unwrap(),
            xy: false,
        }
    }

    fn grads_of(m: &Visuomotor, device: &Device) -> (bool, bool) {
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.5f32; 4], [2, 2]), device);
        let img = Tensor::<4>::from_data(TensorData::new(vec![0.5f32; 128], [2, 1, 8, 8]), device);
        let mut g = GradientsParams::from_grads(m.forward(x, img).sum().backward(), m);
        let enc = g.remove::<4>(m.encoder.convs[0].weight.id).is_some();
        let lat = g.remove::<2>(m.latent.mlp.layers[0].weight.id).is_some();
        (enc, lat)
    }

    #[test]
    fn the_chained_forward_pass_is_the_encoder_then_forward_latent_bit_for_bit() {
        let device = crate::device();
        let mut rng = SplitMix64::new(8);
        let values =
            |n: usize, rng: &mut SplitMix64| (0..n).map(|_| rng.uniform() as f32).collect::<Vec<_>>();
        let x = Tensor::<2>::from_data(TensorData::new(values(6, &mut rng), [3, 2]), &device);
        let img = Tensor::<4>::from_data(TensorData::new(values(192, &mut rng), [3, 1, 8, 8]), &device);
        for xy in [false, true] {
            let mut m = net(&device);
            if xy {
                m.xy = true;
                m.latent = LatentMap::new(4, &[4], 4, &mut rng, &device);
            }
            let run = |chained: bool| {
                let out = if chained {
                    m.forward(x.clone(), img.clone())
                } else {
                    m.forward_latent(x.clone(), m.encoder.forward(img.clone()))
                };
                let mut g = GradientsParams::from_grads((out.clone() * out.clone()).sum().backward(), &m);
                let mut grads = vec![out.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()];
                for l in m.latent.mlp.layers.iter().chain(m.policy.mlp.layers.iter()).chain([&m.encoder.fc]) {
                    grads.push(
                        g.remove::<2>(l.weight.id)
                            .unwrap()
                            .into_data()
                            .convert::<f32>()
                            .try_to_vec::<f32>()
                            .unwrap(),
                    );
                }
                grads.push(
                    g.remove::<4>(m.encoder.convs[0].weight.id)
                        .unwrap()
                        .into_data()
                        .convert::<f32>()
                        .try_to_vec::<f32>()
                        .unwrap(),
                );
                grads
            };
            assert_eq!(run(true), run(false), "xy {xy}");
        }
    }

    /// `head` (`modes` components) trained full-batch on inputs `x` `[N, 1]` and actions `u`
    /// `[N * du]`; the decoded actions on `probe` `[M, 1]` and the head outputs there.
    fn fit_head(
        head: Head,
        modes: usize,
        du: usize,
        x: &[f32],
        u: &[f32],
        probe: &[f32],
    ) -> (Vec<f32>, Vec<f32>) {
        let device = crate::device();
        let p = PolicyConfig { hidden: vec![32, 32], head, modes, obstacles: SetConfig::default() };
        let actions = Actions::new(&p, du, Stats::identity(du), true);
        let mut mlp = Mlp::new(&p.sizes(1, du), &mut SplitMix64::new(5), &device);
        let mut optim = crate::cpu::adam();
        let xs = tensor2(x.to_vec(), x.len(), 1, &device);
        for _ in 0..400 {
            let loss = actions.loss(mlp.forward(xs.clone()), u, &device);
            let grads = GradientsParams::from_grads(loss.backward(), &mlp);
            mlp = optim.step(1e-2, mlp, grads);
        }
        let out = mlp.forward(tensor2(probe.to_vec(), probe.len(), 1, &device));
        let raw = out.clone().into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
        (actions.decode(out), raw)
    }

    #[test]
    fn mixture_head_recovers_both_modes_where_squared_error_predicts_their_mean() {
        // Whatever x is, half the actions are +1 and half −1 (every other row).
        let mut rng = SplitMix64::new(3);
        let x: Vec<f32> = (0..400).map(|_| rng.uniform() as f32 * 2.0 - 1.0).collect();
        let u: Vec<f32> = (0..400).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let probe = [-0.9f32, -0.3, 0.0, 0.4, 0.8];
        let (mse, _) = fit_head(Head::Regression, 1, 1, &x, &u, &probe);
        for a in &mse {
            assert!(a.abs() < 0.2, "squared error predicts the modes' mean 0, not {a}");
        }
        let (mix, raw) = fit_head(Head::Mixture, 2, 1, &x, &u, &probe);
        for (a, row) in mix.iter().zip(raw.chunks(6)) {
            assert!((a.abs() - 1.0).abs() < 0.1, "the mixture acts on a mode (±1), not {a}");
            let (l0, l1) = (row[0], row[1]);
            let w0 = 1.0 / (1.0 + (l1 - l0).exp());
            assert!((0.3..0.7).contains(&w0), "both modes weigh about a half, not {w0} and {}", 1.0 - w0);
            let mut means = [row[2], row[3]];
            means.sort_by(f32::total_cmp);
            assert!((means[0] + 1.0).abs() < 0.1 && (means[1] - 1.0).abs() < 0.1, "means {means:?}");
            let std = |r: f32| (1.0 + r.exp()).ln() + MIN_STD;
            assert!(std(row[4]) < 0.2 && std(row[5]) < 0.2, "each mode is narrow: {row:?}");
        }
    }

    #[test]
    fn joint_head_acts_on_the_likeliest_move_where_per_component_heads_combine_two() {
        // Moves (1, −1) 40 %, (−1, 1) 35 %, (−1, −1) 25 %: each component on its own is −1 more
        // often, so the per-component head picks (−1, −1), the rarest move; the joint one the
        // likeliest, (1, −1).
        let pattern: [[f32; 2]; 20] = std::array::from_fn(|i| match i {
            0..8 => [1.0, -1.0],
            8..15 => [-1.0, 1.0],
            _ => [-1.0, -1.0],
        });
        // Whole blocks of the pattern at each of three inputs, so that those are its
        // frequencies at every input the heads are asked about.
        let probe = [-0.7f32, 0.1, 0.6];
        let x: Vec<f32> = (0..600).map(|i| probe[(i / 20) % 3]).collect();
        let u: Vec<f32> = (0..600).flat_map(|i| pattern[i % 20]).collect();
        let (joint, _) = fit_head(Head::Joint, 0, 2, &x, &u, &probe);
        let (each, _) = fit_head(Head::Classification, 0, 2, &x, &u, &probe);
        for i in 0..probe.len() {
            assert_eq!(&joint[2 * i..2 * i + 2], &[1.0, -1.0], "joint at {}", probe[i]);
            assert_eq!(&each[2 * i..2 * i + 2], &[-1.0, -1.0], "per component at {}", probe[i]);
        }
    }

    #[test]
    fn head_losses_are_their_hand_computed_values() {
        let device = crate::device();
        let loss = |p: &PolicyConfig, du: usize, out: Vec<f32>, u: &[f32]| {
            let a = Actions::new(p, du, Stats::identity(du), true);
            let n = out.len();
            a.loss(tensor2(out, 1, n, &device), u, &device).into_scalar::<f32>()
        };
        // Nine equal logits: ln 9, whatever the move.
        let joint = PolicyConfig { head: Head::Joint, ..PolicyConfig::default() };
        assert!((loss(&joint, 2, vec![0.0; 9], &[1.0, 0.0]) - 9f32.ln()).abs() < 1e-5);
        // One logit of 3 at index 5 = (0, 1) (1·3 + 2): −log softmax at 5.
        let mut out = vec![0.0f32; 9];
        out[5] = 3.0;
        let want = (8.0 + 3f32.exp()).ln() - 3.0;
        assert!((loss(&joint, 2, out.clone(), &[0.0, 1.0]) - want).abs() < 1e-5);
        let a = Actions::new(&joint, 2, Stats::identity(2), true);
        assert_eq!(a.decode(tensor2(out, 1, 9, &device)), vec![0.0, 1.0]);
        // One component of mean 0 and softplus(r) + MIN_STD = 1: the standard normal's
        // −log density at 0.5, ln(2π)/2 + 0.125; two equal components give the same.
        let r = ((1.0 - MIN_STD).exp() - 1.0).ln();
        let one = PolicyConfig { head: Head::Mixture, modes: 1, ..PolicyConfig::default() };
        let want = 0.5 * (2.0 * std::f32::consts::PI).ln() + 0.125;
        assert!((loss(&one, 1, vec![0.0, 0.0, r], &[0.5]) - want).abs() < 1e-5);
        let two = PolicyConfig { modes: 2, ..one };
        assert!((loss(&two, 1, vec![0.7, 0.7, 0.0, 0.0, r, r], &[0.5]) - want).abs() < 1e-5);
        // The most likely component's mean, in raw units.
        let a = Actions::new(&two, 1, Stats { mean: vec![10.0], std: vec![2.0] }, false);
        assert_eq!(a.decode(tensor2(vec![0.1, 0.9, -1.0, 1.5, r, r], 1, 6, &device)), vec![13.0]);
    }

    #[test]
    fn heads_that_cannot_fit_the_actions_are_refused() {
        let head = |head, modes| PolicyConfig { head, modes, ..PolicyConfig::default() };
        let err = check_head(&head(Head::Joint, 5), 3, false, "policy.head").unwrap_err().to_string();
        assert!(err.contains("policy.head") && err.contains("discrete"), "{err}");
        let err = check_head(&head(Head::Joint, 5), 7, true, "policy.head").unwrap_err().to_string();
        assert!(err.contains("at most 6"), "{err}");
        let err = check_head(&head(Head::Mixture, 0), 2, false, "policy.head").unwrap_err().to_string();
        assert!(err.contains("policy.modes") && err.contains("1 to 64"), "{err}");
        assert!(check_head(&head(Head::Mixture, 3), 2, false, "policy.head").is_ok());
        assert!(check_head(&head(Head::Joint, 5), 2, true, "head").is_ok());
    }

    #[test]
    fn freezing_is_undone_by_reimporting() {
        let device = crate::device();
        let m = freeze_latent(net(&device));
        assert_eq!(grads_of(&m, &device), (false, true), "Latent: only f_latent gets gradients");
        let saver = NamedSaver { device: device.clone(), meta: BTreeMap::new(), refreeze: false };
        let w = WeightMap::from_tensors(Saver::<Visuomotor>::export(&saver, &m));
        let m = Saver::<Visuomotor>::import(&saver, m, &w).unwrap();
        assert_eq!(grads_of(&m, &device), (true, true), "E2E after Latent: everything gets gradients");
    }
}
