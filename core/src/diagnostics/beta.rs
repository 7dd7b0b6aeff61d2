//! Beta posteriors: moments, credible intervals, information gain, comparisons.

use serde::Serialize;
use statrs::distribution::{Beta, Continuous, ContinuousCDF};
use statrs::function::gamma::digamma;

/// A Beta(α, β) distribution over a preference probability φ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BetaPosterior {
    /// α: prior α0 plus (weighted) votes won.
    pub alpha: f64,
    /// β: prior β0 plus (weighted) votes lost.
    pub beta: f64,
}

impl BetaPosterior {
    /// Beta(α, β); both must be positive and finite.
    pub fn new(alpha: f64, beta: f64) -> Option<Self> {
        (alpha > 0.0 && beta > 0.0 && alpha.is_finite() && beta.is_finite())
            .then_some(BetaPosterior { alpha, beta })
    }

    fn dist(&self) -> Beta {
        Beta::new(self.alpha, self.beta).expect("validated parameters")
    }

    /// Mean α / (α + β).
    pub fn mean(&self) -> f64 {
        self.alpha / (self.alpha + self.beta)
    }

    /// Variance αβ / ((α + β)² (α + β + 1)) — the paper's Eq. 20.
    pub fn variance(&self) -> f64 {
        let s = self.alpha + self.beta;
        self.alpha * self.beta / (s * s * (s + 1.0))
    }

    /// Effective count α + β (prior pseudo-counts included).
    pub fn effective_count(&self) -> f64 {
        self.alpha + self.beta
    }

    /// P(φ ≤ x).
    pub fn cdf(&self, x: f64) -> f64 {
        self.dist().cdf(x)
    }

    /// Density at x.
    pub fn pdf(&self, x: f64) -> f64 {
        self.dist().pdf(x)
    }

    /// Quantile function.
    pub fn quantile(&self, p: f64) -> f64 {
        self.dist().inverse_cdf(p.clamp(0.0, 1.0))
    }

    /// Equal-tailed credible interval holding `mass` (e.g. 0.95).
    pub fn equal_tailed(&self, mass: f64) -> (f64, f64) {
        let t = (1.0 - mass) / 2.0;
        (self.quantile(t), self.quantile(1.0 - t))
    }

    /// Highest-density (shortest) interval holding `mass`: the lower tail probability is
    /// chosen by golden-section search, since for a unimodal Beta the width is unimodal in
    /// it. For U- or J-shaped Betas (α < 1 or β < 1) this is the shortest single interval.
    pub fn highest_density(&self, mass: f64) -> (f64, f64) {
        let d = self.dist();
        let width = |p: f64| d.inverse_cdf((p + mass).min(1.0)) - d.inverse_cdf(p);
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let (mut lo, mut hi) = (0.0, 1.0 - mass);
        let mut x1 = hi - g * (hi - lo);
        let mut x2 = lo + g * (hi - lo);
        let (mut f1, mut f2) = (width(x1), width(x2));
        for _ in 0..80 {
            if f1 < f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - g * (hi - lo);
                f1 = width(x1);
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + g * (hi - lo);
                f2 = width(x2);
            }
            if hi - lo < 1e-12 {
                break;
            }
        }
        let p = 0.5 * (lo + hi);
        (d.inverse_cdf(p), d.inverse_cdf((p + mass).min(1.0)))
    }

    /// Expected information gain (nats) of one more Bernoulli(φ) vote: the mutual
    /// information H(Y) − E[H(Y | φ)], in closed form with digamma:
    /// E[φ ln φ] = m (ψ(α+1) − ψ(α+β+1)), E[(1−φ) ln(1−φ)] = (1−m)(ψ(β+1) − ψ(α+β+1)).
    pub fn expected_information_gain(&self) -> f64 {
        let (a, b) = (self.alpha, self.beta);
        let m = self.mean();
        let h = |p: f64| {
            if p <= 0.0 || p >= 1.0 {
                0.0
            } else {
                -(p * p.ln() + (1.0 - p) * (1.0 - p).ln())
            }
        };
        let psi_ab = digamma(a + b + 1.0);
        let e_cond = -(m * (digamma(a + 1.0) - psi_ab) + (1.0 - m) * (digamma(b + 1.0) - psi_ab));
        (h(m) - e_cond).max(0.0)
    }

    /// P(X > Y) for independent X ~ self, Y ~ other: ∫ f_X(x) F_Y(x) dx by composite
    /// Simpson over the central 1 − 2·10⁻¹² of X.
    pub fn prob_greater(&self, other: &BetaPosterior) -> f64 {
        let (dx, dy) = (self.dist(), other.dist());
        let (lo, hi) = (dx.inverse_cdf(1e-12), dx.inverse_cdf(1.0 - 1e-12));
        let n = 1024;
        let h = (hi - lo) / n as f64;
        let f = |x: f64| dx.pdf(x) * dy.cdf(x);
        let mut s = f(lo) + f(hi);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            s += w * f(lo + i as f64 * h);
        }
        (s * h / 3.0).clamp(0.0, 1.0)
    }
}
