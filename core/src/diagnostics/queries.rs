//! Query suggestions: which pairs to show annotators next.
//!
//! Candidates are the set's pairs. Each pair's θ = P(a ≻ b) has a Beta posterior; the next
//! vote is worth its expected information gain about θ (closed form, see
//! [`BetaPosterior::expected_information_gain`](super::beta::BetaPosterior::expected_information_gain)), with the posterior variance as tie-break.
//! Pairs never shown (not in the set) have only the prior and would all rank equal, so
//! they are not proposed here.

use serde::Serialize;

use super::pairs::PairStats;

/// A suggested query.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Query {
    /// Pair id.
    pub pair: u32,
    /// Expected information gain of one more vote, in nats.
    pub eig: f64,
    /// Posterior variance of θ.
    pub variance: f64,
    /// Posterior mean of θ.
    pub mean: f64,
}

/// Pairs ranked by information gain (highest first), at most `k`.
pub fn suggest(pairs: &[PairStats], k: usize) -> Vec<Query> {
    let mut q: Vec<Query> = pairs
        .iter()
        .map(|p| Query {
            pair: p.pair,
            eig: p.posterior.expected_information_gain(),
            variance: p.posterior.variance(),
            mean: p.posterior.mean(),
        })
        .collect();
    q.sort_by(|a, b| {
        b.eig
            .total_cmp(&a.eig)
            .then(b.variance.total_cmp(&a.variance))
            .then(a.pair.cmp(&b.pair))
    });
    q.truncate(k);
    q
}
