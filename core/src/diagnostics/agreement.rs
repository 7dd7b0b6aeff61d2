//! Agreement between raters and groups: Fleiss' κ, Krippendorff's α (nominal), tie and flip
//! rates, per-round and per-group agreement.
//!
//! Items are pairs; categories are first / second / tie; every raw vote is one rating.

use serde::Serialize;

use super::pairs::{flipped, ByPair, Majority, PairStats};
use crate::data::prefs::PreferenceSet;

/// Fleiss' κ over items given as category counts. Items may have different numbers of
/// ratings (the usual generalisation: per-item agreement P_i averaged over items with at
/// least two ratings, category shares pooled over those items). `None` when fewer than one
/// such item exists or chance agreement is 1 (a single category used throughout).
pub fn fleiss_kappa<I: IntoIterator<Item = [u32; 3]>>(items: I) -> Option<f64> {
    let (mut pbar, mut n_items, mut totals, mut all) = (0.0, 0usize, [0.0f64; 3], 0.0);
    for c in items {
        let n: u64 = c.iter().map(|&x| x as u64).sum();
        if n < 2 {
            continue;
        }
        let n = n as f64;
        let sq: f64 = c.iter().map(|&x| (x as f64) * (x as f64)).sum();
        pbar += (sq - n) / (n * (n - 1.0));
        n_items += 1;
        for k in 0..3 {
            totals[k] += c[k] as f64;
        }
        all += n;
    }
    if n_items == 0 {
        return None;
    }
    let pbar = pbar / n_items as f64;
    let pe: f64 = totals.iter().map(|t| (t / all) * (t / all)).sum();
    if (1.0 - pe).abs() < 1e-15 {
        return None;
    }
    Some((pbar - pe) / (1.0 - pe))
}

/// Krippendorff's α for nominal data, from the coincidence matrix: units are items with at
/// least two ratings. `None` when there is no pairable rating or no expected disagreement.
pub fn krippendorff_alpha<I: IntoIterator<Item = [u32; 3]>>(items: I) -> Option<f64> {
    let mut o = [[0.0f64; 3]; 3];
    for c in items {
        let m: u64 = c.iter().map(|&x| x as u64).sum();
        if m < 2 {
            continue;
        }
        let m = m as f64;
        for a in 0..3 {
            for b in 0..3 {
                let pairs = c[a] as f64 * (c[b] as f64 - if a == b { 1.0 } else { 0.0 });
                o[a][b] += pairs / (m - 1.0);
            }
        }
    }
    let nc: Vec<f64> = (0..3).map(|a| o[a].iter().sum()).collect();
    let n: f64 = nc.iter().sum();
    if n <= 1.0 {
        return None;
    }
    let (mut d_o, mut d_e) = (0.0, 0.0);
    for a in 0..3 {
        for b in 0..3 {
            if a != b {
                d_o += o[a][b];
                d_e += nc[a] * nc[b];
            }
        }
    }
    if d_e <= 0.0 {
        return None;
    }
    Some(1.0 - (n - 1.0) * d_o / d_e)
}

/// Statistics of one round.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoundStats {
    /// Round number.
    pub round: u16,
    /// Votes cast in it.
    pub votes: u64,
    /// Pairs with votes in it.
    pub pairs: usize,
    /// Tie votes / votes.
    pub tie_rate: f64,
    /// Fleiss' κ within the round.
    pub fleiss_kappa: Option<f64>,
    /// Pairs with a decisive majority both here and in the previous round.
    pub compared_with_previous: usize,
    /// Of those, how many switched sides.
    pub flips_from_previous: usize,
}

/// Statistics of the whole set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetStats {
    /// All votes.
    pub votes: u64,
    /// Pairs.
    pub pairs: usize,
    /// Groups.
    pub groups: usize,
    /// Tie votes / votes.
    pub tie_rate: f64,
    /// Fleiss' κ over all votes.
    pub fleiss_kappa: Option<f64>,
    /// Krippendorff's α (nominal) over all votes.
    pub krippendorff_alpha: Option<f64>,
    /// Pairs with decisive majorities in at least two rounds.
    pub multi_round_pairs: usize,
    /// Of those, pairs whose majority switched sides at least once.
    pub flipped_pairs: usize,
    /// flipped_pairs / multi_round_pairs.
    pub flip_rate: Option<f64>,
    /// Per round, in order.
    pub rounds: Vec<RoundStats>,
}

/// Whole-set and per-round statistics.
pub fn set_stats(set: &PreferenceSet, pairs: &[PairStats]) -> SetStats {
    let items = || pairs.iter().map(|p| [p.first, p.second, p.tie]);
    let votes: u64 = items()
        .map(|c| c.iter().map(|&x| x as u64).sum::<u64>())
        .sum();
    let ties: u64 = pairs.iter().map(|p| p.tie as u64).sum();
    let rounds = set.rounds();
    let np = set.pairs.len();
    // Per pair and round: counts; rounds are few, so a dense table per round is fine.
    let mut per_round: Vec<Vec<[u32; 3]>> = vec![vec![[0; 3]; np]; rounds.len()];
    for v in &set.votes {
        let r = rounds.binary_search(&v.round).expect("round listed");
        let c = &mut per_round[r][v.pair as usize];
        c[0] += v.first;
        c[1] += v.second;
        c[2] += v.tie;
    }
    let maj = |c: &[u32; 3]| Majority::of(c[0] as f64, c[1] as f64, c[2] as f64);
    let mut round_stats = Vec::new();
    for (k, &r) in rounds.iter().enumerate() {
        let cur = &per_round[k];
        let rv: u64 = cur
            .iter()
            .map(|c| c.iter().map(|&x| x as u64).sum::<u64>())
            .sum();
        let rt: u64 = cur.iter().map(|c| c[2] as u64).sum();
        let (mut cmp, mut flips) = (0, 0);
        if k > 0 {
            for (a, b) in per_round[k - 1].iter().zip(cur) {
                let (ma, mb) = (maj(a), maj(b));
                if ma.is_decisive() && mb.is_decisive() {
                    cmp += 1;
                    flips += (ma != mb) as usize;
                }
            }
        }
        round_stats.push(RoundStats {
            round: r,
            votes: rv,
            pairs: cur.iter().filter(|c| c.iter().any(|&x| x > 0)).count(),
            tie_rate: if rv > 0 { rt as f64 / rv as f64 } else { 0.0 },
            fleiss_kappa: fleiss_kappa(cur.iter().copied()),
            compared_with_previous: cmp,
            flips_from_previous: flips,
        });
    }
    let (mut multi, mut flipped_n) = (0, 0);
    // Indexes a column (pair p) across the per-round rows, which an iterator cannot.
    #[allow(clippy::needless_range_loop)]
    for p in 0..np {
        let seq: Vec<(u16, Majority)> = (0..rounds.len())
            .map(|k| (rounds[k], maj(&per_round[k][p])))
            .collect();
        if seq.iter().filter(|s| s.1.is_decisive()).count() >= 2 {
            multi += 1;
            flipped_n += flipped(&seq) as usize;
        }
    }

    SetStats {
        votes,
        pairs: np,
        groups: set.groups.len(),
        tie_rate: if votes > 0 {
            ties as f64 / votes as f64
        } else {
            0.0
        },
        fleiss_kappa: fleiss_kappa(items()),
        krippendorff_alpha: krippendorff_alpha(items()),
        multi_round_pairs: multi,
        flipped_pairs: flipped_n,
        flip_rate: (multi > 0).then(|| flipped_n as f64 / multi as f64),
        rounds: round_stats,
    }
}

/// One group's agreement with the others.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupAgreement {
    /// Group index.
    pub group: u16,
    /// Group name.
    pub name: String,
    /// Votes the group cast.
    pub votes: u64,
    /// Its tie votes / its votes.
    pub tie_rate: f64,
    /// Pairs where both this group and the pooled other groups have a decisive majority.
    pub compared: usize,
    /// Share of those where the two majorities agree.
    pub agreement: Option<f64>,
}

/// Agreement of every group with the pooled majority of the other groups.
pub fn group_agreement(set: &PreferenceSet, by: &ByPair) -> Vec<GroupAgreement> {
    let ng = set.groups.len();
    let mut votes = vec![0u64; ng];
    let mut ties = vec![0u64; ng];
    let mut compared = vec![0usize; ng];
    let mut agree = vec![0usize; ng];
    let mut per = vec![[0.0f64; 3]; ng];
    for p in 0..set.pairs.len() {
        per.iter_mut().for_each(|c| *c = [0.0; 3]);
        let mut tot = [0.0f64; 3];
        for v in by.votes(set, p) {
            let c = &mut per[v.group as usize];
            c[0] += v.first as f64;
            c[1] += v.second as f64;
            c[2] += v.tie as f64;
            tot[0] += v.first as f64;
            tot[1] += v.second as f64;
            tot[2] += v.tie as f64;
            votes[v.group as usize] += (v.first + v.second + v.tie) as u64;
            ties[v.group as usize] += v.tie as u64;
        }
        for g in 0..ng {
            let c = per[g];
            let mine = Majority::of(c[0], c[1], c[2]);
            if !mine.is_decisive() {
                continue;
            }
            let others = Majority::of(tot[0] - c[0], tot[1] - c[1], tot[2] - c[2]);
            if others.is_decisive() {
                compared[g] += 1;
                agree[g] += (others == mine) as usize;
            }
        }
    }
    (0..ng)
        .map(|g| GroupAgreement {
            group: g as u16,
            name: set.groups[g].name.clone(),
            votes: votes[g],
            tie_rate: if votes[g] > 0 {
                ties[g] as f64 / votes[g] as f64
            } else {
                0.0
            },
            compared: compared[g],
            agreement: (compared[g] > 0).then(|| agree[g] as f64 / compared[g] as f64),
        })
        .collect()
}
