//! Suspect labels: a group's decisive majority on a pair that the other groups' pooled
//! votes contradict (leave-one-group-out).
//!
//! For pair (a, b) and group g, the others' posterior of θ = P(a ≻ b) is
//! Beta(α0 + F + t·T, β0 + S + t·T) from their raw first / second / tie counts. If g says
//! "first", the contradiction is the posterior mass on the other side, P(θ < ½); for
//! "second", P(θ > ½). Surprisal is −ln of the others' posterior-predictive probability
//! of g's own first/second split (beta-binomial). Suspects are ranked by contradiction,
//! then surprisal.

use serde::Serialize;
use statrs::function::gamma::ln_gamma;

use super::beta::BetaPosterior;
use super::options::Validated;
use super::pairs::{ByPair, Majority};
use crate::data::prefs::PreferenceSet;

/// One suspect (pair, group) label.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Suspect {
    /// Pair id.
    pub pair: u32,
    /// Group index.
    pub group: u16,
    /// Group name.
    pub group_name: String,
    /// The group's majority on the pair.
    pub label: Majority,
    /// The group's (first, second) votes.
    pub votes: (u32, u32),
    /// The other groups' decisive (first, second) votes.
    pub others: (u32, u32),
    /// Posterior mass, under the others' votes, on the opposite side of ½.
    pub contradiction: f64,
    /// −ln predictive probability of the group's split under the others' posterior.
    pub surprisal: f64,
}

fn ln_beta(a: f64, b: f64) -> f64 {
    ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b)
}

/// ln of the beta-binomial probability of k successes in n given Beta(a, b).
fn ln_beta_binomial(k: f64, n: f64, a: f64, b: f64) -> f64 {
    ln_gamma(n + 1.0) - ln_gamma(k + 1.0) - ln_gamma(n - k + 1.0) + ln_beta(k + a, n - k + b)
        - ln_beta(a, b)
}

/// All suspects, most contradicted first.
pub fn suspects(set: &PreferenceSet, by: &ByPair, v: &Validated) -> Vec<Suspect> {
    let (a0, b0) = v.opts.prior;
    let t = v.opts.tie_weight;
    let ng = set.groups.len();
    let mut out = Vec::new();
    let mut per = vec![[0u32; 3]; ng];
    for p in 0..set.pairs.len() {
        per.iter_mut().for_each(|c| *c = [0; 3]);
        let mut tot = [0u32; 3];
        for x in by.votes(set, p) {
            let c = &mut per[x.group as usize];
            c[0] += x.first;
            c[1] += x.second;
            c[2] += x.tie;
            tot[0] += x.first;
            tot[1] += x.second;
            tot[2] += x.tie;
        }
        for (g, &c) in per.iter().enumerate() {
            let label = Majority::of(c[0] as f64, c[1] as f64, c[2] as f64);
            if !label.is_decisive() {
                continue;
            }
            let (of, os, ot) = (tot[0] - c[0], tot[1] - c[1], tot[2] - c[2]);
            if of + os < v.opts.min_other_votes {
                continue;
            }
            let post = BetaPosterior::new(
                a0 + of as f64 + t * ot as f64,
                b0 + os as f64 + t * ot as f64,
            )
            .expect("validated prior");
            let below = post.cdf(0.5);
            let contradiction = if label == Majority::First {
                below
            } else {
                1.0 - below
            };
            let n = (c[0] + c[1]) as f64;
            let surprisal = -ln_beta_binomial(c[0] as f64, n, post.alpha, post.beta);
            out.push(Suspect {
                pair: p as u32,
                group: g as u16,
                group_name: set.groups[g].name.clone(),
                label,
                votes: (c[0], c[1]),
                others: (of, os),
                contradiction,
                surprisal,
            });
        }
    }
    out.sort_by(|x, y| {
        y.contradiction
            .total_cmp(&x.contradiction)
            .then(y.surprisal.total_cmp(&x.surprisal))
            .then(x.pair.cmp(&y.pair))
            .then(x.group.cmp(&y.group))
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_binomial_sums_to_one() {
        let s: f64 = (0..=7)
            .map(|k| ln_beta_binomial(k as f64, 7.0, 2.5, 1.5).exp())
            .sum();
        assert!((s - 1.0).abs() < 1e-12, "{s}");
        // Beta(1,1) gives the uniform 1/(n+1).
        assert!((ln_beta_binomial(2.0, 4.0, 1.0, 1.0).exp() - 0.2).abs() < 1e-12);
    }
}
