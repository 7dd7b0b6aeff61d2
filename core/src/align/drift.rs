//! Drift (issue 21): how far the aligned policy has moved from the data the reference
//! imitates, as its BC loss on held-out windows of the dataset against the reference's.
//!
//! The windows are BC's (one per time step, the policy's normalisers); the held-out ones are
//! the time steps no labelled segment covers, when the labels are on the dataset itself
//! (locomotion), or every time step when the labels are on rollouts (manipulation: the demos
//! are never aligned on). A fixed sample of them, with fixed diffusion steps and noise
//! shared by both policies, makes the two losses comparable and a round's number
//! reproducible. Diffusion policies: the ε-prediction loss (mean over elements); mixture
//! policies: the negative log-likelihood per element.
//!
//! May import: [`crate::data`], [`crate::diagnostics`], [`crate::policy`] and
//! [`super::train`].

use burn::tensor::{Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::train::Reference;
use crate::data::store::TrajectoryStore;
use crate::policy::diffusion::ddpm_loss;
use crate::policy::windows::windows;
use crate::policy::Schedule;

/// A fixed sample of held-out BC windows (only the sampled ones are kept: the sample lives
/// as long as the run).
pub struct HeldOut {
    /// Normalised conditions of the sampled windows, `n · To · O`.
    obs: Vec<f32>,
    /// Normalised chunks of the sampled windows, `n · H · A`.
    act: Vec<f32>,
    n: usize,
    dims: (usize, usize),
    /// Whether the windows avoid every labelled time step (false: there were none left, and
    /// the sample is drawn from all of them).
    pub held_out: bool,
}

/// Draws `n` windows of `store` (with the policy's windows and normalisers) from the time
/// steps `covered` does not mark (one flag per row of `store`; `None`: none covered), with
/// `seed`.
pub fn held_out(
    store: &TrajectoryStore,
    policy: &Reference,
    covered: Option<&[bool]>,
    n: usize,
    seed: u64,
) -> HeldOut {
    let (cfg, on, an) = match policy {
        Reference::Diffusion(p) => (&p.config, &p.obs_norm, &p.act_norm),
        Reference::Gmm(p) => (&p.config, &p.obs_norm, &p.act_norm),
    };
    let data = windows(store, cfg, on, an);
    // Window k is time step s of episode e, in the order `windows` cuts them.
    let rows: Vec<usize> = store
        .episodes
        .iter()
        .flat_map(|e| e.start..e.start + e.len)
        .collect();
    let free: Vec<usize> = (0..data.n)
        .filter(|&k| covered.is_none_or(|c| !c.get(rows[k]).copied().unwrap_or(false)))
        .collect();
    let (pool, held) = if free.is_empty() {
        ((0..data.n).collect::<Vec<_>>(), false)
    } else {
        (free, true)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD21F7);
    let count = if pool.is_empty() { 0 } else { n };
    let (od, ad) = (store.obs_dim(), store.act_dim());
    let (oc, ac) = (cfg.obs_steps * od, cfg.horizon * ad);
    let (mut obs, mut act) = (
        Vec::with_capacity(count * oc),
        Vec::with_capacity(count * ac),
    );
    for _ in 0..count {
        let k = pool[rng.random_range(0..pool.len())];
        obs.extend_from_slice(&data.obs[k * oc..(k + 1) * oc]);
        act.extend_from_slice(&data.act[k * ac..(k + 1) * ac]);
    }
    HeldOut {
        obs,
        act,
        n: count,
        dims: (od, ad),
        held_out: held,
    }
}

/// The BC losses of `policy` and of `reference` on the windows of `h`, with the same
/// diffusion steps and noise from `seed`: (policy's, reference's).
pub fn bc_losses(policy: &Reference, reference: &Reference, h: &HeldOut, seed: u64) -> (f64, f64) {
    let device = crate::policy::backend::device();
    let cfg = reference.bc_config();
    let n = h.n;
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let (od, ad) = h.dims;
    let cond = Tensor::<3>::from_data(
        TensorData::new(h.obs.clone(), [n, cfg.obs_steps, od]),
        &device,
    );
    let x0 = Tensor::<3>::from_data(
        TensorData::new(h.act.clone(), [n, cfg.horizon, ad]),
        &device,
    );
    let one = |p: &Reference| -> f64 {
        match p {
            Reference::Diffusion(p) => {
                let s = Schedule::squared_cosine(p.config.diffusion_steps);
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD21F7);
                ddpm_loss(
                    &p.model,
                    &s,
                    x0.clone(),
                    cond.clone(),
                    &mut rng,
                    p.config.prediction,
                )
                .into_scalar::<f32>() as f64
            }
            Reference::Gmm(p) => {
                let lp = p.model.log_prob(cond.clone(), x0.clone());
                -(lp.mean().into_scalar::<f32>() as f64) / (cfg.horizon * ad) as f64
            }
        }
    };
    (one(policy), one(reference))
}

/// Which rows of `store` the segments of `set` (labels on that store) cover.
pub fn covered_rows(set: &crate::data::prefs::PreferenceSet, store: &TrajectoryStore) -> Vec<bool> {
    use crate::diagnostics::posteriors::{index_rows, segment_rows};
    let rows = store.len();
    let index = index_rows(set, store);
    let mut c = vec![false; rows];
    for &s in &set.segments {
        for r in segment_rows(index.as_deref(), rows, s).unwrap_or_default() {
            if let Some(x) = c.get_mut(r) {
                *x = true;
            }
        }
    }
    c
}
