//! Instruments of a finished round (issue 21): how wrong the round's labels were, how well
//! the prior predicts what comes next and what is true, how strong it is, and how far the
//! running Ā is from the exact one. Computed from the preference set, the segments'
//! ground-truth returns (when the data has rewards) and the round's results; written to
//! `rounds/r<k>/result.json` by the pipeline and read by the TUI and `uapa report`.
//!
//! May import: [`crate::data`], [`crate::diagnostics`] and [`super::data`].

use serde::{Deserialize, Serialize};

use super::data::{counts_in_rounds, round_pairs, Ties};
use crate::data::prefs::PreferenceSet;
use crate::diagnostics::margins::{pearson, ranks};

/// The instruments of one round; `None` where an input is missing (no rewards, no prior,
/// no next round) or a correlation is undefined (fewer than two points, no spread).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RoundQuality {
    /// Share of the round's decided pairs (label ≠ ½, returns unequal) whose label (the share
    /// of the round's votes) points against the ground-truth returns: the label flip rate.
    pub flip_rate: Option<f64>,
    /// Spearman correlation, over segments the next round votes on, of the prior mean
    /// α/(α+β) with that round's share of votes for the segment. Held out only when the
    /// prior was fitted on the votes so far (`variant = "I"`); `-C` priors have seen them.
    pub prior_vs_next_share: Option<f64>,
    /// Spearman correlation of the prior mean with the segments' ground-truth returns.
    pub prior_vs_return: Option<f64>,
    /// Mean of α_τ + β_τ over segments (the prior's strength, in pseudo-votes).
    pub prior_strength_mean: Option<f64>,
    /// Standard deviation of α_τ + β_τ over segments.
    pub prior_strength_sd: Option<f64>,
    /// Spearman correlation of the implicit advantage A(τ) after the round with the
    /// segments' ground-truth returns.
    pub advantage_vs_return: Option<f64>,
    /// The exact Ā: the mean of A(τ) over every segment of the set after the round (one
    /// noise draw per window).
    pub abar_exact: f64,
    /// The running Ā estimate at the round's end (`abar = "ema"` only).
    pub abar_running: Option<f64>,
    /// Drift: the evaluated policy's BC loss on held-out dataset windows
    /// ([`super::drift`]), filled in by the pipeline.
    #[serde(default)]
    pub bc_loss_policy: Option<f64>,
    /// The reference's BC loss on the same windows, steps and noise.
    #[serde(default)]
    pub bc_loss_reference: Option<f64>,
    /// Whether those windows avoid every labelled time step.
    #[serde(default)]
    pub bc_loss_held_out: Option<bool>,
}

/// What [`round_quality`] reads.
pub struct RoundInputs<'a> {
    /// The preference set.
    pub set: &'a PreferenceSet,
    /// The round's id in the set.
    pub round: u16,
    /// The next round's id, if any.
    pub next: Option<u16>,
    /// Ground-truth return per segment, when the data has rewards.
    pub returns: Option<&'a [f64]>,
    /// The prior (α_τ, β_τ) per segment the round used; empty without a prior.
    pub priors: &'a [(f64, f64)],
    /// A(τ) per segment after the round.
    pub advantages: &'a [f64],
    /// The running Ā at the round's end.
    pub abar_running: Option<f64>,
    /// How ties enter the labels.
    pub ties: Ties,
}

fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    pearson(&ranks(x), &ranks(y))
}

/// The instruments of a round.
pub fn round_quality(i: &RoundInputs<'_>) -> RoundQuality {
    let n = i.set.segments.len();
    let returns = i.returns.filter(|r| r.len() == n);
    let flip_rate = returns.and_then(|r| {
        let (mut decided, mut flipped) = (0usize, 0usize);
        for (p, y) in round_pairs(i.set, i.round, i.ties) {
            let pr = i.set.pairs[p as usize];
            let gap = r[pr.a as usize] - r[pr.b as usize];
            if y == 0.5 || gap == 0.0 {
                continue;
            }
            decided += 1;
            flipped += ((y > 0.5) != (gap > 0.0)) as usize;
        }
        (decided > 0).then(|| flipped as f64 / decided as f64)
    });
    let priors = (i.priors.len() == n).then_some(i.priors);
    let mean: Option<Vec<f64>> =
        priors.map(|p| p.iter().map(|&(a, b)| a / (a + b).max(1e-12)).collect());
    let prior_vs_next_share = match (&mean, i.next) {
        (Some(m), Some(next)) => {
            let (won, lost) = counts_in_rounds(i.set, |r| r == next, 0.5);
            let (x, y): (Vec<f64>, Vec<f64>) = (0..n)
                .filter(|&s| won[s] + lost[s] > 0.0)
                .map(|s| (m[s], won[s] / (won[s] + lost[s])))
                .unzip();
            spearman(&x, &y)
        }
        _ => None,
    };
    let prior_vs_return = match (&mean, returns) {
        (Some(m), Some(r)) => spearman(m, r),
        _ => None,
    };
    let strength: Option<Vec<f64>> = priors.map(|p| p.iter().map(|&(a, b)| a + b).collect());
    let (prior_strength_mean, prior_strength_sd) = match &strength {
        Some(s) if !s.is_empty() => {
            let m = s.iter().sum::<f64>() / s.len() as f64;
            let v = s.iter().map(|x| (x - m).powi(2)).sum::<f64>() / s.len() as f64;
            (Some(m), Some(v.sqrt()))
        }
        _ => (None, None),
    };
    let advantage_vs_return = returns
        .filter(|_| i.advantages.len() == n)
        .and_then(|r| spearman(i.advantages, r));
    let abar_exact = i.advantages.iter().sum::<f64>() / i.advantages.len().max(1) as f64;
    RoundQuality {
        flip_rate,
        prior_vs_next_share,
        prior_vs_return,
        prior_strength_mean,
        prior_strength_sd,
        advantage_vs_return,
        abar_exact,
        abar_running: i.abar_running,
        ..RoundQuality::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::prefs::{Group, GroupKind, IndexSpace, Pair, Segment, Votes};

    /// Four segments with returns 0 < 1 < 2 < 3; round 0 labels three pairs, one of them
    /// against the returns; round 1 votes on all four segments.
    fn set() -> PreferenceSet {
        let mut s = PreferenceSet::new(None, IndexSpace::Raw);
        s.add_group(Group {
            name: "g".into(),
            kind: GroupKind::Scripted,
            sources: vec![],
            note: String::new(),
        })
        .unwrap();
        for k in 0..4 {
            s.segments.push(Segment {
                start: 10 * k,
                len: 5,
            });
        }
        s.pairs = vec![
            Pair { a: 0, b: 1 },
            Pair { a: 2, b: 3 },
            Pair { a: 3, b: 0 },
            Pair { a: 1, b: 2 },
        ];
        let v = |pair, round, first, second, tie| Votes {
            pair,
            group: 0,
            round,
            first,
            second,
            tie,
        };
        s.votes = vec![
            v(0, 0, 0, 1, 0), // 1 ≻ 0: right
            v(1, 0, 1, 0, 0), // 2 ≻ 3: wrong
            v(2, 0, 1, 0, 0), // 3 ≻ 0: right
            v(3, 0, 0, 0, 1), // tie: not decided
            v(2, 1, 1, 0, 0), // round 1: 3 ≻ 0
            v(3, 1, 0, 1, 0), //          2 ≻ 1
        ];
        s
    }

    #[test]
    fn instruments_of_a_small_round_by_hand() {
        let s = set();
        let returns = [0.0, 1.0, 2.0, 3.0];
        // Prior means 0.2, 0.4, 0.6, 0.8 (rising with the return); strengths 5, 5, 5, 10.
        let priors = [(1.0, 4.0), (2.0, 3.0), (3.0, 2.0), (8.0, 2.0)];
        let adv = [-1.0, 0.5, 0.0, 2.5];
        let q = round_quality(&RoundInputs {
            set: &s,
            round: 0,
            next: Some(1),
            returns: Some(&returns),
            priors: &priors,
            advantages: &adv,
            abar_running: Some(0.4),
            ties: Ties::Half,
        });
        // 3 decided pairs, 1 against the returns.
        assert!((q.flip_rate.unwrap() - 1.0 / 3.0).abs() < 1e-12);
        // Round 1 shares: segment 0: 0, 1: 0, 2: 1, 3: 1; prior means rank 1..4.
        // Spearman of (1, 2, 3, 4) with ranks (1.5, 1.5, 3.5, 3.5) = 0.8944 (= 2/√5).
        assert!((q.prior_vs_next_share.unwrap() - 2.0 / 5f64.sqrt()).abs() < 1e-12);
        assert!((q.prior_vs_return.unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(q.prior_strength_mean, Some(6.25));
        assert!((q.prior_strength_sd.unwrap() - (75f64 / 16.0).sqrt()).abs() < 1e-12);
        // Advantage ranks (1, 3, 2, 4) against (1, 2, 3, 4): ρ = 1 − 6·2 / (4·15) = 0.8.
        assert!((q.advantage_vs_return.unwrap() - 0.8).abs() < 1e-12);
        assert_eq!(q.abar_exact, 0.5);
        assert_eq!(q.abar_running, Some(0.4));
        // Without rewards, priors or a next round the dependent instruments are absent.
        let q = round_quality(&RoundInputs {
            set: &s,
            round: 0,
            next: None,
            returns: None,
            priors: &[],
            advantages: &adv,
            abar_running: None,
            ties: Ties::Half,
        });
        assert_eq!(
            (q.flip_rate, q.prior_vs_next_share, q.prior_strength_mean),
            (None, None, None)
        );
    }
}
