//! Per-pair statistics: vote totals, majority, entropy, posterior P(a ≻ b), dissenting
//! groups and flips between rounds.

use serde::Serialize;

use super::beta::BetaPosterior;
use super::options::Validated;
use crate::data::prefs::{PreferenceSet, Votes};

/// The winning category of a vote tally.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Majority {
    /// More votes for the first segment than for anything else.
    First,
    /// More votes for the second segment.
    Second,
    /// More tie votes than either side.
    Tie,
    /// No single largest category (or no votes).
    Split,
}

impl Majority {
    /// The unique largest of (first, second, tie).
    pub fn of(first: f64, second: f64, tie: f64) -> Majority {
        let m = first.max(second).max(tie);
        if m <= 0.0 {
            return Majority::Split;
        }
        let n = [first, second, tie].iter().filter(|&&x| x == m).count();
        if n > 1 {
            Majority::Split
        } else if first == m {
            Majority::First
        } else if second == m {
            Majority::Second
        } else {
            Majority::Tie
        }
    }

    /// True for `First` or `Second`.
    pub fn is_decisive(self) -> bool {
        matches!(self, Majority::First | Majority::Second)
    }

    /// snake_case name for tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Majority::First => "first",
            Majority::Second => "second",
            Majority::Tie => "tie",
            Majority::Split => "split",
        }
    }
}

/// Statistics of one pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairStats {
    /// Pair id.
    pub pair: u32,
    /// Raw votes for the first segment (all groups and rounds).
    pub first: u32,
    /// Raw votes for the second segment.
    pub second: u32,
    /// Raw tie votes.
    pub tie: u32,
    /// Majority of the raw votes.
    pub majority: Majority,
    /// Share of the votes in the largest category.
    pub majority_share: f64,
    /// Shannon entropy of (first, second, tie) shares, in bits (0 … log2 3).
    pub entropy_bits: f64,
    /// Posterior of θ = P(a ≻ b): Beta(α0 + first + t·tie, β0 + second + t·tie), weighted.
    pub posterior: BetaPosterior,
    /// Groups whose own majority is decisive and differs from the overall decisive majority.
    pub dissenting: Vec<u16>,
    /// Rounds with votes on this pair.
    pub rounds: u16,
    /// Did the decisive majority switch between first and second from one round to a later
    /// one?
    pub flipped: bool,
}

/// Vote rows grouped by pair (compressed rows: `idx[off[p]..off[p+1]]`).
pub struct ByPair {
    off: Vec<usize>,
    idx: Vec<u32>,
}

impl ByPair {
    /// Groups `set.votes` by pair.
    pub fn new(set: &PreferenceSet) -> Self {
        let n = set.pairs.len();
        let mut off = vec![0usize; n + 1];
        for v in &set.votes {
            off[v.pair as usize + 1] += 1;
        }
        for i in 0..n {
            off[i + 1] += off[i];
        }
        let mut fill = off.clone();
        let mut idx = vec![0u32; set.votes.len()];
        for (i, v) in set.votes.iter().enumerate() {
            let p = v.pair as usize;
            idx[fill[p]] = i as u32;
            fill[p] += 1;
        }
        ByPair { off, idx }
    }

    /// Vote rows of pair `p`.
    pub fn votes<'a>(
        &'a self,
        set: &'a PreferenceSet,
        p: usize,
    ) -> impl Iterator<Item = &'a Votes> + 'a {
        self.idx[self.off[p]..self.off[p + 1]]
            .iter()
            .map(move |&i| &set.votes[i as usize])
    }
}

/// Entropy in bits of the shares of `c`.
pub fn entropy_bits(c: [f64; 3]) -> f64 {
    let n: f64 = c.iter().sum();
    if n <= 0.0 {
        return 0.0;
    }
    -c.iter()
        .filter(|&&x| x > 0.0)
        .map(|&x| {
            let p = x / n;
            p * p.log2()
        })
        .sum::<f64>()
}

/// Majority of each round with votes on one pair, in round order.
fn round_majorities(votes: &[&Votes]) -> Vec<(u16, Majority)> {
    let mut rounds: Vec<u16> = votes.iter().map(|v| v.round).collect();
    rounds.sort_unstable();
    rounds.dedup();
    rounds
        .into_iter()
        .map(|r| {
            let mut c = [0.0; 3];
            for v in votes.iter().filter(|v| v.round == r) {
                c[0] += v.first as f64;
                c[1] += v.second as f64;
                c[2] += v.tie as f64;
            }
            (r, Majority::of(c[0], c[1], c[2]))
        })
        .collect()
}

/// True when consecutive decisive round majorities switch sides.
pub fn flipped(seq: &[(u16, Majority)]) -> bool {
    let decisive: Vec<Majority> = seq
        .iter()
        .map(|x| x.1)
        .filter(|m| m.is_decisive())
        .collect();
    decisive.windows(2).any(|w| w[0] != w[1])
}

/// Statistics of every pair, in pair-id order.
pub fn pair_stats(set: &PreferenceSet, v: &Validated, by: &ByPair) -> Vec<PairStats> {
    let (a0, b0) = v.opts.prior;
    let t = v.opts.tie_weight;
    let ng = set.groups.len();
    (0..set.pairs.len())
        .map(|p| {
            let rows: Vec<&Votes> = by.votes(set, p).collect();
            // u64: a file's counts are bounded per pair (MAX_PAIR_VOTES), a set built in
            // code need not be.
            let (mut raw, mut wt) = ([0u64; 3], [0.0f64; 3]);
            let mut per_group = vec![[0.0f64; 3]; ng];
            for x in &rows {
                let w = v.weight(x.group, x.round);
                raw[0] += x.first as u64;
                raw[1] += x.second as u64;
                raw[2] += x.tie as u64;
                wt[0] += w * x.first as f64;
                wt[1] += w * x.second as f64;
                wt[2] += w * x.tie as f64;
                let g = &mut per_group[x.group as usize];
                g[0] += x.first as f64;
                g[1] += x.second as f64;
                g[2] += x.tie as f64;
            }
            let c = [raw[0] as f64, raw[1] as f64, raw[2] as f64];
            let total: f64 = c.iter().sum();
            let majority = Majority::of(c[0], c[1], c[2]);
            let dissenting = if majority.is_decisive() {
                per_group
                    .iter()
                    .enumerate()
                    .filter(|(_, g)| {
                        let m = Majority::of(g[0], g[1], g[2]);
                        m.is_decisive() && m != majority
                    })
                    .map(|(i, _)| i as u16)
                    .collect()
            } else {
                Vec::new()
            };
            let seq = round_majorities(&rows);
            PairStats {
                pair: p as u32,
                // Within u32 for every set add_vote or a reader built (MAX_PAIR_VOTES).
                first: raw[0].min(u32::MAX as u64) as u32,
                second: raw[1].min(u32::MAX as u64) as u32,
                tie: raw[2].min(u32::MAX as u64) as u32,
                majority,
                majority_share: if total > 0.0 {
                    c.iter().cloned().fold(0.0, f64::max) / total
                } else {
                    0.0
                },
                entropy_bits: entropy_bits(c),
                posterior: BetaPosterior::new(a0 + wt[0] + t * wt[2], b0 + wt[1] + t * wt[2])
                    .expect("validated prior"),
                dissenting,
                rounds: seq.len() as u16,
                flipped: flipped(&seq),
            }
        })
        .collect()
}
