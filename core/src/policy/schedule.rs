//! Noise schedules and the DDPM / DDIM update rules (Chi et al.'s settings: squared-cosine
//! schedule, 100 training steps, ε-prediction, fixed-small variance, clipped samples).
//!
//! These are scalar formulas in `f64`, shared by every backend; the samplers apply them to
//! tensors elementwise. Definitions follow Ho et al. (2020) and Song et al. (2021):
//! ᾱ(t) = cos²(((t/T + s)/(1 + s))·π/2) with s = 0.008, β_i = min(1 − ᾱ((i+1)/T)/ᾱ(i/T), 0.999)
//! (Nichol & Dhariwal's "squaredcos_cap_v2"), α_i = 1 − β_i, ᾱ_i = Π_{j≤i} α_j.

use serde::{Deserialize, Serialize};

/// A discrete noise schedule over `T` training steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// β_i, i = 0 … T−1.
    pub betas: Vec<f64>,
    /// ᾱ_i = Π_{j≤i} (1 − β_j).
    pub alphas_cumprod: Vec<f64>,
}

/// The cosine ᾱ(t) of Nichol & Dhariwal at continuous time t ∈ [0, 1].
pub fn cosine_alpha_bar(t: f64) -> f64 {
    let s = 0.008;
    ((t + s) / (1.0 + s) * std::f64::consts::FRAC_PI_2)
        .cos()
        .powi(2)
}

impl Schedule {
    /// The squared-cosine schedule with `steps` training steps (β capped at 0.999).
    pub fn squared_cosine(steps: usize) -> Self {
        let t = steps as f64;
        let betas: Vec<f64> = (0..steps)
            .map(|i| {
                let (a, b) = (i as f64 / t, (i + 1) as f64 / t);
                (1.0 - cosine_alpha_bar(b) / cosine_alpha_bar(a)).min(0.999)
            })
            .collect();
        let mut acc = 1.0;
        let alphas_cumprod = betas
            .iter()
            .map(|b| {
                acc *= 1.0 - b;
                acc
            })
            .collect();
        Schedule {
            betas,
            alphas_cumprod,
        }
    }

    /// Number of training steps T.
    pub fn len(&self) -> usize {
        self.betas.len()
    }

    /// True when the schedule has no steps.
    pub fn is_empty(&self) -> bool {
        self.betas.is_empty()
    }

    /// ᾱ before step `t` (ᾱ_{t−1}), with ᾱ_{−1} = 1.
    pub fn alpha_bar_prev(&self, t: usize) -> f64 {
        if t == 0 {
            1.0
        } else {
            self.alphas_cumprod[t - 1]
        }
    }

    /// Coefficients of q(x_t | x_0) = N(√ᾱ_t x_0, (1 − ᾱ_t) I): (√ᾱ_t, √(1 − ᾱ_t)).
    pub fn q_coefficients(&self, t: usize) -> (f64, f64) {
        let a = self.alphas_cumprod[t];
        (a.sqrt(), (1.0 - a).sqrt())
    }

    /// One DDPM step for ε-prediction with clipped x̂_0 and fixed-small variance.
    /// Returns the coefficients (c_x0, c_xt, σ) of x_{t−1} = c_x0·clip(x̂_0) + c_xt·x_t + σ·z,
    /// where x̂_0 = (x_t − √(1 − ᾱ_t) ε̂) / √ᾱ_t; σ = 0 at t = 0.
    pub fn ddpm_coefficients(&self, t: usize) -> (f64, f64, f64) {
        let ab = self.alphas_cumprod[t];
        let ab_prev = self.alpha_bar_prev(t);
        let beta = self.betas[t];
        let alpha = 1.0 - beta;
        let c_x0 = ab_prev.sqrt() * beta / (1.0 - ab);
        let c_xt = alpha.sqrt() * (1.0 - ab_prev) / (1.0 - ab);
        let var = (beta * (1.0 - ab_prev) / (1.0 - ab)).max(1e-20);
        (c_x0, c_xt, if t > 0 { var.sqrt() } else { 0.0 })
    }

    /// DDIM timesteps for `k` sampling steps ("leading" spacing: step ratio T / k, largest
    /// first), e.g. T = 100, k = 10 → 90, 80, …, 0.
    pub fn ddim_timesteps(&self, k: usize) -> Vec<usize> {
        let k = k.clamp(1, self.len());
        let ratio = self.len() / k;
        (0..k).rev().map(|i| i * ratio).collect()
    }
}

/// x̂_0 from x_t and ε̂ for ε-prediction: (x_t − √(1 − ᾱ_t) ε̂) / √ᾱ_t.
pub fn predict_x0(x_t: f64, eps: f64, alpha_bar: f64) -> f64 {
    (x_t - (1.0 - alpha_bar).sqrt() * eps) / alpha_bar.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squared_cosine_closed_form() {
        let s = Schedule::squared_cosine(100);
        assert_eq!(s.len(), 100);
        // β_0 = 1 − ᾱ(0.01)/ᾱ(0) by hand.
        let f = |t: f64| {
            ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
                .cos()
                .powi(2)
        };
        assert!((s.betas[0] - (1.0 - f(0.01) / f(0.0))).abs() < 1e-15);
        // Without the cap, ᾱ_i telescopes to ᾱ((i+1)/T)/ᾱ(0).
        for i in [0, 10, 50, 90] {
            let want = f((i + 1) as f64 / 100.0) / f(0.0);
            assert!((s.alphas_cumprod[i] - want).abs() < 1e-12, "i={i}");
        }
        // The last β hits the 0.999 cap (ᾱ(1) = cos²(π/2) ≈ 0).
        assert_eq!(s.betas[99], 0.999);
        assert!(s.betas.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn ddpm_coefficients_reconstruct_the_posterior_mean() {
        let s = Schedule::squared_cosine(100);
        // With the true ε, x̂_0 = x_0 and the posterior mean of q(x_{t−1} | x_t, x_0) is
        // c_x0·x_0 + c_xt·x_t; at t = 0 it returns x_0 exactly.
        let (x0, eps) = (0.3, -1.2);
        let (a, b) = s.q_coefficients(0);
        let xt = a * x0 + b * eps;
        let (c0, ct, sigma) = s.ddpm_coefficients(0);
        assert!((c0 * predict_x0(xt, eps, s.alphas_cumprod[0]) + ct * xt - x0).abs() < 1e-12);
        assert_eq!(sigma, 0.0);
        // Coefficients of a mean-preserving step: c_x0 + c_xt·√ᾱ_t = √ᾱ_{t−1}.
        for t in 1..100 {
            let (c0, ct, _) = s.ddpm_coefficients(t);
            let lhs = c0 + ct * s.alphas_cumprod[t].sqrt();
            assert!((lhs - s.alpha_bar_prev(t).sqrt()).abs() < 1e-12, "t={t}");
        }
    }

    #[test]
    fn ddim_leading_timesteps() {
        let s = Schedule::squared_cosine(100);
        assert_eq!(
            s.ddim_timesteps(10),
            vec![90, 80, 70, 60, 50, 40, 30, 20, 10, 0]
        );
        assert_eq!(s.ddim_timesteps(100).len(), 100);
        assert_eq!(s.ddim_timesteps(0), vec![0]);
    }
}
