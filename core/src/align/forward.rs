//! The forward pass of an alignment step: a batch of segments gathered into windows, the
//! windows' noise drawn, θ's and the frozen reference's ε-errors (or log-likelihoods), and
//! from them each segment's implicit advantage A(τ) and θ's BC term. Used by
//! [`super::train`] (one thread) and [`super::shard`] (one shard a thread).

use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::loss::{diffusion_advantage, likelihood_advantage};
use super::terms::Forward;
use super::train::{Aligner, Learner};
use crate::policy::diffusion::{q_sample, AsEpsilon};
use crate::policy::net::EpsModel;

/// A step's random draws per window, in window order: diffusion steps and ε (empty for the
/// Gaussian-mixture learner, whose likelihood needs none).
pub(super) struct Noise {
    pub(super) t: Vec<usize>,
    pub(super) eps: Vec<f32>,
}

impl Aligner {
    /// Windows of segments `segs`: (conditions, chunks, weights `[N, W]`, valid mask).
    pub(super) fn gather(
        &self,
        segs: &[usize],
        device: &Device,
    ) -> (Tensor<3>, Tensor<3>, Tensor<2>, Vec<f32>) {
        let d = &self.data;
        let (w, oc, ac) = (d.windows, d.obs_steps * d.obs_dim, d.horizon * d.act_dim);
        let (mut o, mut a, mut wt, mut valid) = (
            Vec::with_capacity(segs.len() * w * oc),
            Vec::with_capacity(segs.len() * w * ac),
            Vec::with_capacity(segs.len() * w),
            Vec::with_capacity(segs.len() * w),
        );
        for &s in segs {
            o.extend_from_slice(&d.obs[s * w * oc..(s + 1) * w * oc]);
            a.extend_from_slice(&d.act[s * w * ac..(s + 1) * w * ac]);
            wt.extend_from_slice(&self.weights[s * w..(s + 1) * w]);
            valid.extend(d.valid[s * w..(s + 1) * w].iter().map(|&v| v as u8 as f32));
        }
        let n = segs.len() * w;
        (
            Tensor::from_data(TensorData::new(o, [n, d.obs_steps, d.obs_dim]), device),
            Tensor::from_data(TensorData::new(a, [n, d.horizon, d.act_dim]), device),
            Tensor::from_data(TensorData::new(wt, [segs.len(), w]), device),
            valid,
        )
    }

    /// A(τ) of segments `segs` and θ's BC term, on `device` (autodiff to train), drawing
    /// the windows' noise from `rng`.
    pub(super) fn forward(
        &self,
        segs: &[usize],
        rng: &mut ChaCha8Rng,
        device: &Device,
        plain: &Device,
    ) -> Forward {
        let noise = self.draw(segs.len() * self.data.windows, rng);
        self.forward_on(&self.learner, segs, &noise, None, true, device, plain)
    }

    /// The noise of `windows` windows: their diffusion steps, then their ε, in window order.
    pub(super) fn draw(&self, windows: usize, rng: &mut ChaCha8Rng) -> Noise {
        match &self.learner {
            Learner::Diffusion { schedule, .. } => {
                let t: Vec<usize> = (0..windows)
                    .map(|_| rng.random_range(0..schedule.len()))
                    .collect();
                let n = windows * self.data.horizon * self.data.act_dim;
                let eps = (0..n).map(|_| StandardNormal.sample(rng)).collect();
                Noise { t, eps }
            }
            Learner::Gmm { .. } => Noise {
                t: Vec::new(),
                eps: Vec::new(),
            },
        }
    }

    /// A(τ) of segments `segs` under `learner` with the given noise (one entry per window of
    /// `segs`), and θ's BC term normalised by `valid` windows (`None`: those of `segs`; a
    /// shard passes the whole batch's count so the shards' terms add up). With
    /// `split_reference` the frozen reference's forward runs on a second thread.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn forward_on(
        &self,
        learner: &Learner,
        segs: &[usize],
        noise: &Noise,
        valid_windows: Option<f32>,
        split_reference: bool,
        device: &Device,
        plain: &Device,
    ) -> Forward {
        let (cond, x0, weights, valid) = self.gather(segs, device);
        let (n, w) = (segs.len(), self.data.windows);
        let nv = valid_windows.unwrap_or_else(|| valid.iter().sum::<f32>().max(1.0));
        let valid_t = Tensor::<1>::from_data(TensorData::new(valid.clone(), [n * w]), device);
        let elems = (self.data.horizon * self.data.act_dim) as f32;
        match learner {
            Learner::Diffusion {
                theta,
                reference,
                schedule,
                prediction,
            } => {
                // An x₀-predicting pair is compared in ε-space, as the paper's losses are
                // written (policy/diffusion.rs); for ε-prediction these are the networks.
                let theta = AsEpsilon::new(theta, schedule, *prediction);
                let reference = AsEpsilon::new(reference, schedule, *prediction);
                let [_, h, a] = x0.dims();
                let t = &noise.t;
                let eps_data = TensorData::new(noise.eps.clone(), [n * w, h, a]);
                let eps = Tensor::<3>::from_data(eps_data.clone(), plain);
                let x0_plain = Tensor::<3>::from_data(x0.to_data(), plain);
                let cond_plain = Tensor::<3>::from_data(cond.to_data(), plain);
                // The reference sees exactly θ's noisy input, step and noise.
                let xt_plain = q_sample(schedule, x0_plain, t, eps.clone());
                let xt = Tensor::<3>::from_data(xt_plain.to_data(), device);
                let eps_theta = Tensor::<3>::from_data(eps_data, device);
                let reference_err = || {
                    (reference.predict(xt_plain, t, cond_plain) - eps)
                        .powf_scalar(2.0)
                        .sum_dim(2)
                        .sum_dim(1)
                        .reshape([n * w])
                        .into_data()
                };
                let theta_err = || {
                    (theta.predict(xt, t, cond) - eps_theta)
                        .powf_scalar(2.0)
                        .sum_dim(2)
                        .sum_dim(1)
                        .reshape([n * w])
                };
                // Unsharded, the frozen reference's forward runs on a second thread while
                // θ's runs here: the CPU backend runs element-wise work on the calling
                // thread, so two independent forwards keep both cores busy. Same inputs,
                // same numbers. A shard already has a thread of its own.
                let (ref_err, err) = if split_reference {
                    std::thread::scope(|sc| {
                        let reference_side = sc.spawn(reference_err);
                        let err = theta_err();
                        (reference_side.join().expect("reference forward"), err)
                    })
                } else {
                    let r = reference_err();
                    (r, theta_err())
                };
                let ref_err = Tensor::<1>::from_data(ref_err, device);
                let bc = (err.clone() * valid_t).sum() / (nv * elems);
                let d = (err - ref_err).reshape([n, w]);
                let scale = (self.config.alpha * schedule.len() as f64) as f32;
                Forward {
                    a: diffusion_advantage(d, weights, scale),
                    bc,
                }
            }
            Learner::Gmm { theta, reference } => {
                let cond_plain = Tensor::<3>::from_data(cond.to_data(), plain);
                let x0_plain = Tensor::<3>::from_data(x0.to_data(), plain);
                let lp_ref = reference.log_prob(cond_plain, x0_plain);
                let lp_ref = Tensor::<1>::from_data(lp_ref.into_data(), device);
                let lp = theta.log_prob(cond, x0);
                let bc = (lp.clone() * valid_t).sum().neg() / (nv * elems);
                let lr = (lp - lp_ref).reshape([n, w]);
                Forward {
                    a: likelihood_advantage(lr, weights, self.config.alpha as f32),
                    bc,
                }
            }
        }
    }
}
