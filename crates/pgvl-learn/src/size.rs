//! What a network costs before it is built: parameter counts from the architecture configs and a
//! memory estimate for training, so that a config or a checkpoint asking for more than the
//! machine has is refused with the estimate instead of aborting on allocation.

use crate::architecture::{Architecture, Dims};
use crate::nn::{EncoderConfig, PolicyConfig, SlotLayout};
use crate::{LearnError, Result};

/// Parameters and per-sample activations of a network, in f32 values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cost {
    /// Trainable parameters.
    pub params: u128,
    /// Activation values one training sample keeps for the backward pass.
    pub activations: u128,
}

impl std::ops::Add for Cost {
    type Output = Cost;
    fn add(self, o: Cost) -> Cost {
        Cost {
            params: self.params.saturating_add(o.params),
            activations: self.activations.saturating_add(o.activations),
        }
    }
}

impl Cost {
    /// An MLP with layer widths `sizes` (input first).
    pub fn mlp(sizes: &[usize]) -> Self {
        let params = sizes
            .windows(2)
            .fold(0u128, |a, w| a.saturating_add((w[0] as u128 + 1).saturating_mul(w[1] as u128)));
        let activations = sizes.iter().fold(0u128, |a, &s| a.saturating_add(s as u128));
        Self { params, activations }
    }

    /// π_mp (or the image-BC head) from `d_in` inputs to `du` action components.
    pub fn policy(cfg: &PolicyConfig, d_in: usize, du: usize) -> Self {
        Self::mlp(&cfg.sizes(d_in, du))
    }

    /// π_mp for `dx + dy` inputs, with its obstacle-set encoder where `cfg` has one and `slots`
    /// gives y's slots (each slot's activations counted once per slot).
    pub fn policy_net(cfg: &PolicyConfig, dx: usize, dy: usize, du: usize, slots: SlotLayout) -> Self {
        let set = &cfg.obstacles;
        let (true, Some(n)) = (set.enabled(), slots.slots(dy)) else {
            return Self::policy(cfg, dx + dy, du);
        };
        let context = dx + slots.goal_dim;
        let mut sizes = vec![slots.slot_width + if set.context { context } else { 0 }];
        sizes.extend(&set.hidden);
        let shared = Self::mlp(&sizes);
        let pooled = set.hidden.last().copied().unwrap_or(0);
        let per_slot =
            Cost { params: shared.params, activations: shared.activations.saturating_mul(n as u128) };
        per_slot + Self::policy(cfg, context + pooled, du)
    }

    /// The encoder g_enc on `h × w` images (3×3 stride-2 convolutions, then a linear layer to z).
    pub fn encoder(cfg: &EncoderConfig, h: usize, w: usize) -> Self {
        let mut c = Self::default();
        let (mut c_in, mut side) = (1u128, (h as u128).saturating_mul(w as u128));
        c.activations = c.activations.saturating_add(side);
        for &ch in &cfg.channels {
            let ch = ch as u128;
            c.params = c.params.saturating_add(ch.saturating_mul(c_in).saturating_mul(9).saturating_add(ch));
            side /= 4;
            c.activations = c.activations.saturating_add(ch.saturating_mul(side.max(1)));
            c_in = ch;
        }
        c + Self::mlp(&[usize::try_from(c_in.saturating_mul(side.max(1))).unwrap_or(usize::MAX), cfg.latent])
    }

    /// The decoder g_dec mirroring [`Cost::encoder`] (4×4 transposed convolutions).
    pub fn decoder(cfg: &EncoderConfig, h: usize, w: usize) -> Self {
        let mut c = Self::default();
        let mut chans: Vec<u128> = cfg.channels.iter().rev().map(|&c| c as u128).collect();
        chans.push(1);
        let n = cfg.channels.len() as u32;
        let mut side = (h as u128).saturating_mul(w as u128) >> n.saturating_mul(2).min(127);
        let first = chans[0].saturating_mul(side.max(1));
        c.params = c.params.saturating_add((cfg.latent as u128 + 1).saturating_mul(first));
        c.activations = c.activations.saturating_add((cfg.latent as u128).saturating_add(first));
        for pair in chans.windows(2) {
            c.params = c
                .params
                .saturating_add(pair[0].saturating_mul(pair[1]).saturating_mul(16).saturating_add(pair[1]));
            side = side.saturating_mul(4);
            c.activations = c.activations.saturating_add(pair[1].saturating_mul(side));
        }
        c
    }

    /// The whole network of architecture `a`, for the dimensions `d`.
    pub fn of_architecture(a: &Architecture, d: &Dims) -> Self {
        let policy = |p: &PolicyConfig| Self::policy_net(p, d.dx, d.dy, d.du, d.slots);
        match a {
            Architecture::Policy { policy: p } => policy(p),
            Architecture::Autoencoder { encoder: e } => {
                Self::encoder(e, d.h, d.w) + Self::decoder(e, d.h, d.w)
            }
            Architecture::Visuomotor { encoder: e, latent_hidden, xy, policy: p } => {
                let out = if *xy { d.dx + d.dy } else { d.dy };
                Self::encoder(e, d.h, d.w) + Self::mlp(&widths(e.latent, latent_hidden, out)) + policy(p)
            }
            Architecture::ImageBc { encoder: e, policy: p } => {
                Self::encoder(e, d.h, d.w) + Self::policy(p, e.latent + d.dx, d.du)
            }
            Architecture::EnvDecoder { encoder: e, latent_hidden, policy: p } => {
                Self::encoder(e, d.h, d.w) + Self::mlp(&widths(e.latent, latent_hidden, d.dy)) + policy(p)
            }
        }
    }

    /// Bytes that training this network on batches of `batch` needs, roughly: the parameters,
    /// their gradients and Adam's two moments, and the activations and their gradients of a
    /// batch, with room for burn's temporaries.
    pub fn train_bytes(&self, batch: usize) -> u128 {
        self.params
            .saturating_mul(16)
            .saturating_add(self.activations.saturating_mul(16).saturating_mul(batch as u128))
    }
}

/// `[first, hidden.., last]`.
pub(crate) fn widths(first: usize, hidden: &[usize], last: usize) -> Vec<usize> {
    let mut s = vec![first];
    s.extend_from_slice(hidden);
    s.push(last);
    s
}

/// Errors unless `bytes` fit into the memory available (where known; 1 TiB where not), naming
/// `what` and the config keys that set the size.
pub fn check_fits(what: &str, keys: &str, bytes: u128) -> Result<()> {
    let available = pgvl_data::available_memory().unwrap_or(1 << 40);
    if bytes > available {
        return Err(LearnError::TooLarge { what: what.into(), keys: keys.into(), needed: bytes, available });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Autoencoder, Decoder, Encoder, Head, Mlp};
    use crate::weights::Named;
    use pgvl_world::SplitMix64;

    fn count<M: Named>(m: &M) -> u128 {
        let mut out = Vec::new();
        m.export("", &mut out);
        out.iter().map(|t| t.values.len() as u128).sum()
    }

    #[test]
    fn parameter_counts_match_the_networks() {
        let device = crate::device().inner();
        let mut rng = SplitMix64::new(0);
        for (cfg, h, w) in [
            (EncoderConfig::default(), 32, 32),
            (EncoderConfig { channels: vec![16, 32, 64, 128], latent: 64 }, 64, 64),
            (EncoderConfig { channels: vec![4], latent: 3 }, 8, 6),
        ] {
            let enc = Encoder::new(&cfg, h, w, &mut rng, &device).unwrap();
            let dec = Decoder::new(&cfg, h, w, &mut rng, &device).unwrap();
            assert_eq!(Cost::encoder(&cfg, h, w).params, count(&enc), "{cfg:?}");
            assert_eq!(Cost::decoder(&cfg, h, w).params, count(&dec), "{cfg:?}");
            let _ = Autoencoder { encoder: enc, decoder: dec };
        }
        let p = PolicyConfig { hidden: vec![7, 5], head: Head::Classification, ..PolicyConfig::default() };
        let m = Mlp::new(&p.sizes(4, 2), &mut rng, &device);
        assert_eq!(Cost::policy(&p, 4, 2).params, count(&m));
    }

    #[test]
    fn widths_near_the_integer_limit_saturate_instead_of_overflowing() {
        let huge = usize::MAX / 2;
        let e = EncoderConfig { channels: vec![huge, huge, huge], latent: huge };
        let c = Cost::encoder(&e, 32, 32) + Cost::decoder(&e, 32, 32);
        assert_eq!(c.train_bytes(usize::MAX), u128::MAX);
        let p = PolicyConfig { hidden: vec![huge; 3], head: Head::Regression, ..PolicyConfig::default() };
        assert!(Cost::policy(&p, huge, huge).train_bytes(huge) > 1 << 100);
    }

    #[test]
    fn huge_widths_do_not_fit() {
        let p = PolicyConfig { hidden: vec![100_000_000], head: Head::Regression, ..PolicyConfig::default() };
        let bytes = Cost::policy(&p, 4, 2).train_bytes(256);
        assert!(bytes > 400_000_000_000, "{bytes}");
        assert!(check_fits("π_mp", "policy.hidden", bytes).is_err());
        assert!(check_fits("π_mp", "policy.hidden", 1 << 20).is_ok());
    }
}
