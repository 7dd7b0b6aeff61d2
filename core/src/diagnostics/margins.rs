//! Regret margins: given an implicit advantage A(τ) per segment (later from the aligned
//! policy, the paper's Eq. 12), each pair's margin A(a) − A(b), whether its sign agrees with
//! the label majority, and how it tracks the ground-truth return gap where rewards exist.

use serde::Serialize;

use super::pairs::{Majority, PairStats};
use crate::data::prefs::PreferenceSet;

/// Margin of one pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Margin {
    /// Pair id.
    pub pair: u32,
    /// A(a) − A(b).
    pub margin: f64,
    /// Majority of the votes.
    pub majority: Majority,
    /// Sign agrees with a decisive majority (`None` for non-decisive majorities or margin 0).
    pub agrees: Option<bool>,
    /// R(a) − R(b), when segment returns are known.
    pub return_gap: Option<f64>,
}

/// Summary over all pairs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarginSummary {
    /// Pairs.
    pub pairs: usize,
    /// Pairs with a decisive majority and a non-zero margin.
    pub decided: usize,
    /// Of those, margins whose sign agrees.
    pub agree: usize,
    /// agree / decided.
    pub agreement: Option<f64>,
    /// Pearson correlation of margin and return gap.
    pub pearson: Option<f64>,
    /// Spearman rank correlation of margin and return gap.
    pub spearman: Option<f64>,
}

/// Inputs that do not fit the set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MarginError {
    /// Wrong number of values.
    #[error("{what}: {found} values given, the set has {expected} segments")]
    Length {
        /// Which input.
        what: &'static str,
        /// Segments in the set.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// NaN or infinite advantage.
    #[error("advantage of segment {0} is {1}; advantages must be finite")]
    NotFinite(usize, f64),
}

/// Margins of every pair.
pub fn regret_margins(
    set: &PreferenceSet,
    pairs: &[PairStats],
    advantages: &[f64],
    returns: Option<&[f64]>,
) -> Result<(Vec<Margin>, MarginSummary), MarginError> {
    let ns = set.segments.len();
    if advantages.len() != ns {
        return Err(MarginError::Length {
            what: "advantages",
            expected: ns,
            found: advantages.len(),
        });
    }
    if let Some(r) = returns {
        if r.len() != ns {
            return Err(MarginError::Length {
                what: "returns",
                expected: ns,
                found: r.len(),
            });
        }
    }
    if let Some((i, &a)) = advantages.iter().enumerate().find(|(_, a)| !a.is_finite()) {
        return Err(MarginError::NotFinite(i, a));
    }
    let out: Vec<Margin> = pairs
        .iter()
        .map(|ps| {
            let p = set.pairs[ps.pair as usize];
            let margin = advantages[p.a as usize] - advantages[p.b as usize];
            let agrees = match ps.majority {
                Majority::First if margin != 0.0 => Some(margin > 0.0),
                Majority::Second if margin != 0.0 => Some(margin < 0.0),
                _ => None,
            };
            Margin {
                pair: ps.pair,
                margin,
                majority: ps.majority,
                agrees,
                return_gap: returns.map(|r| r[p.a as usize] - r[p.b as usize]),
            }
        })
        .collect();
    let decided = out.iter().filter(|m| m.agrees.is_some()).count();
    let agree = out.iter().filter(|m| m.agrees == Some(true)).count();
    let (x, y): (Vec<f64>, Vec<f64>) = out
        .iter()
        .filter_map(|m| m.return_gap.map(|g| (m.margin, g)))
        .unzip();
    let summary = MarginSummary {
        pairs: out.len(),
        decided,
        agree,
        agreement: (decided > 0).then(|| agree as f64 / decided as f64),
        pearson: pearson(&x, &y),
        spearman: pearson(&ranks(&x), &ranks(&y)),
    };
    Ok((out, summary))
}

/// Pearson correlation; `None` for fewer than two points or zero variance.
pub fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len();
    if n < 2 || n != y.len() {
        return None;
    }
    let mx = x.iter().sum::<f64>() / n as f64;
    let my = y.iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

/// Ranks from 1, ties given their average rank.
pub fn ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}
