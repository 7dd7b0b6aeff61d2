//! Scripted annotator groups: the paper's iterative labelling protocol (§5, App. D.4) on a
//! dataset with ground-truth rewards, with noise models whose settings are known.
//!
//! A pair compares two segments of `segment_len` rows drawn inside episodes, or two whole
//! episodes ([`Unit`]; `trajectory` is the paper's App. D.4, where each episode keeps one prior
//! over all its pairs); `pairs` pairs are drawn once (from the seed alone: the same seed gives the same pairs whatever the noise model, so
//! `none` gives the noise-free labels of any noisy set). Who votes in a round is the
//! [`Scheme`]: the paper's Def. 3.1 has round n labelled by *one* group (`group-per-round`:
//! group n mod groups); `all-groups` (uapa's first default) has every group vote in every
//! round, which averages a round's labels over the groups. Each voting group's `voters` each
//! vote on every pair, from the segments' ground-truth returns distorted by the group's
//! noise model:
//!
//! | noise | a voter's vote |
//! |---|---|
//! | `none` | the segment with the higher return (tie if equal) |
//! | `reversal:f:r` | per round, a fraction `f` of the pairs is picked; on those each voter reverses the true label with probability `r` (paper: f = 0.2, r = 0.5; Table 5: r = 0.25 / 0.5 / 0.75) |
//! | `stochastic[:lo:hi]` | Bradley–Terry: first with probability σ(ΔR / (T·s)), T ~ U(lo, hi) per round (default 1–3), s = std of the pairs' return gaps |
//! | `myopic[:lo:hi]` | compares Σ γ^(L−1−t) r_t, γ ~ U(lo, hi) per round (default 0.5–0.999): later steps weigh more |
//! | `mistake:e` | the true label, flipped with probability e (B-Pref) |
//! | `equal:d` | a tie when |ΔR| < d·s, else the true label (B-Pref) |
//! | `skip:d` | no vote when both segment returns lie below the d-quantile of segment returns (B-Pref) |
//!
//! Segment starts index raw rows (index space `raw`). Everything is seeded.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::data::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use crate::data::store::TrajectoryStore;

/// A noise model of one annotator group.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum Noise {
    /// Perfect voters.
    None,
    /// The paper's reversal: `fraction` of pairs per round, each vote reversed w.p. `rate`.
    Reversal {
        /// Share of pairs picked per round.
        fraction: f64,
        /// Reversal probability on picked pairs.
        rate: f64,
    },
    /// Boltzmann-rational voters with a temperature drawn per round from (lo, hi).
    Stochastic {
        /// Lowest temperature.
        lo: f64,
        /// Highest temperature.
        hi: f64,
    },
    /// Discounted returns with γ drawn per round from (lo, hi).
    Myopic {
        /// Lowest discount.
        lo: f64,
        /// Highest discount.
        hi: f64,
    },
    /// Flips each vote with probability `eps`.
    Mistake {
        /// Flip probability.
        eps: f64,
    },
    /// Ties when the return gap is below `delta` return-gap standard deviations.
    Equal {
        /// Threshold in gap std units.
        delta: f64,
    },
    /// Skips pairs whose segments both fall below the `quantile` of segment returns.
    Skip {
        /// Quantile in (0, 1).
        quantile: f64,
    },
}

impl Noise {
    /// Parses `none`, `reversal:0.2:0.5`, `stochastic`, `stochastic:1:3`, `myopic`,
    /// `myopic:0.5:0.999`, `mistake:0.1`, `equal:0.1`, `skip:0.1`.
    pub fn parse(s: &str) -> Result<Noise, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let num = |i: usize, d: f64| -> Result<f64, String> {
            match parts.get(i) {
                None => Ok(d),
                Some(x) => x
                    .parse::<f64>()
                    .map_err(|_| format!("{s:?}: {x:?} is not a number")),
            }
        };
        let prob = |x: f64, what: &str| -> Result<f64, String> {
            if (0.0..=1.0).contains(&x) {
                Ok(x)
            } else {
                Err(format!("{s:?}: {what} {x} must lie in [0, 1]"))
            }
        };
        let n = match parts[0] {
            "none" => Noise::None,
            "reversal" => Noise::Reversal { fraction: prob(num(1, 0.2)?, "fraction")?, rate: prob(num(2, 0.5)?, "rate")? },
            "stochastic" => Noise::Stochastic { lo: num(1, 1.0)?, hi: num(2, 3.0)? },
            "myopic" => Noise::Myopic { lo: prob(num(1, 0.5)?, "discount")?, hi: prob(num(2, 0.999)?, "discount")? },
            "mistake" => Noise::Mistake { eps: prob(num(1, 0.1)?, "eps")? },
            "equal" => Noise::Equal { delta: num(1, 0.1)? },
            "skip" => Noise::Skip { quantile: prob(num(1, 0.1)?, "quantile")? },
            other => {
                return Err(format!(
                    "unknown noise model {other:?}; use none, reversal:F:R, stochastic[:LO:HI], myopic[:LO:HI], mistake:E, equal:D or skip:Q"
                ))
            }
        };
        match n {
            Noise::Stochastic { lo, hi } if !(0.0 < lo && lo <= hi) => {
                Err(format!("{s:?}: need 0 < lo <= hi"))
            }
            Noise::Myopic { lo, hi } if lo > hi => Err(format!("{s:?}: need lo <= hi")),
            _ => Ok(n),
        }
    }

    fn describe(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// Which groups vote in a round.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// Every group votes on every pair in every round (a round's label is a mean over the
    /// groups: with `reversal:0.2:0.5` and 4 groups its majority is wrong ~0.4 % of the time).
    #[default]
    AllGroups,
    /// Round n is labelled by group n mod groups alone: one label per pair per round, as the
    /// paper's Def. 3.1 (with `reversal:0.2:0.5`, ~10 % of a round's labels are wrong).
    GroupPerRound,
}

impl Scheme {
    /// Parses `all-groups` or `group-per-round`.
    pub fn parse(s: &str) -> Result<Scheme, String> {
        match s {
            "all-groups" => Ok(Scheme::AllGroups),
            "group-per-round" => Ok(Scheme::GroupPerRound),
            other => Err(format!(
                "unknown labelling scheme {other:?}; use all-groups or group-per-round"
            )),
        }
    }

    /// Whether this is the default, [`Scheme::AllGroups`] (left out of cache keys and
    /// configs, so runs made before the option keep their keys).
    pub fn is_all_groups(&self) -> bool {
        *self == Scheme::AllGroups
    }

    /// Whether group `g` of `groups` votes in `round`.
    pub fn votes(&self, g: usize, groups: usize, round: usize) -> bool {
        match self {
            Scheme::AllGroups => true,
            Scheme::GroupPerRound => g == round % groups.max(1),
        }
    }

    /// The name `parse` reads.
    pub fn name(&self) -> &'static str {
        match self {
            Scheme::AllGroups => "all-groups",
            Scheme::GroupPerRound => "group-per-round",
        }
    }
}

/// What a pair compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Unit {
    /// Two random segments of `segment_len` rows inside episodes (uapa's first default: most
    /// segments appear in one pair, so a segment's prior only repeats its pair's votes).
    #[default]
    Segment,
    /// Two whole episodes, compared by return (the paper's App. D.4 on the reference's
    /// rollouts); the loss cuts each into windows at the stride, and each episode keeps one
    /// prior over all its pairs. `segment_len` is unused.
    Trajectory,
}

impl Unit {
    /// Parses `segment` or `trajectory`.
    pub fn parse(s: &str) -> Result<Unit, String> {
        match s {
            "segment" => Ok(Unit::Segment),
            "trajectory" => Ok(Unit::Trajectory),
            other => Err(format!(
                "unknown label unit {other:?}; use segment or trajectory"
            )),
        }
    }

    /// Whether this is the default, [`Unit::Segment`] (left out of cache keys and configs).
    pub fn is_segment(&self) -> bool {
        *self == Unit::Segment
    }
}

/// What to label.
#[derive(Debug, Clone)]
pub struct LabelSpec {
    /// Number of groups.
    pub groups: usize,
    /// Number of rounds.
    pub rounds: usize,
    /// Voters per group.
    pub voters: u32,
    /// Pairs to draw.
    pub pairs: usize,
    /// Segment length.
    pub segment_len: usize,
    /// One noise model for all groups, or one per group.
    pub noise: Vec<Noise>,
    /// Which groups vote in a round.
    pub scheme: Scheme,
    /// What a pair compares: random segments or whole episodes.
    pub unit: Unit,
    /// Whole episodes only: score an episode that ends at a terminal row before this many
    /// rows as if its last reward went on to here ([`TrajectoryStore::padded_return`]; for
    /// manipulation, where a success ends the episode). `None`: the plain sum of rewards.
    pub horizon: Option<usize>,
    /// Seed.
    pub seed: u64,
}

/// Metadata key of a set whose whole-episode labels padded successes to this horizon
/// ([`LabelSpec::horizon`]).
pub const HORIZON_KEY: &str = "annotators/horizon";

/// Ground truth of what the scripted groups did, for checking noise statistics.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LabelStats {
    /// Votes cast, per group and round.
    pub votes: Vec<Vec<u64>>,
    /// Decisive votes against the noise-free label, per group and round.
    pub against_truth: Vec<Vec<u64>>,
    /// Votes skipped, per group and round.
    pub skipped: Vec<Vec<u64>>,
}

/// Why labelling failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LabelError {
    /// The dataset has no rewards.
    #[error("the dataset has no rewards: scripted annotators compare ground-truth returns")]
    NoRewards,
    /// No episode is long enough.
    #[error("no episode has {0} rows; use a shorter --segment-len")]
    TooShort(usize),
    /// Noise list length does not match the groups.
    #[error("{0} noise models for {1} groups: give one for all or one per group")]
    NoiseCount(usize, usize),
    /// Bad counts.
    #[error("groups, rounds, voters and pairs must all be at least 1")]
    Empty,
    /// Trajectory pairs: fewer distinct pairs than asked.
    #[error("{pairs} trajectory pairs asked, but {episodes} episodes give at most {most} distinct pairs: ask fewer pairs or give more episodes (rollouts)")]
    TooFewTrajectories {
        /// Episodes of 2 or more rows.
        episodes: usize,
        /// Pairs asked.
        pairs: usize,
        /// Distinct pairs they give.
        most: usize,
    },
}

/// One pair: (start, length) of each side.
type PairRows = [(usize, usize); 2];

/// `n` pairs of distinct random segments of `l` rows inside episodes.
fn segment_pairs(
    store: &TrajectoryStore,
    l: usize,
    n: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PairRows>, LabelError> {
    let eligible: Vec<(usize, usize)> = store
        .episodes
        .iter()
        .filter(|e| e.len >= l)
        .map(|e| (e.start, e.len - l + 1))
        .collect();
    let total: usize = eligible.iter().map(|e| e.1).sum();
    if total == 0 {
        return Err(LabelError::TooShort(l));
    }
    let draw_start = |rng: &mut ChaCha8Rng| {
        let mut k = rng.random_range(0..total);
        for &(s, m) in &eligible {
            if k < m {
                return s + k;
            }
            k -= m;
        }
        unreachable!("k < total")
    };
    Ok((0..n)
        .map(|_| {
            let a = draw_start(rng);
            let mut b = draw_start(rng);
            while b == a && total > 1 {
                b = draw_start(rng);
            }
            [(a, l), (b, l)]
        })
        .collect())
}

/// `n` distinct pairs of whole episodes (App. D.4: 500 pairs of 560 rollouts), in random
/// order and orientation: each episode takes part in about 2n / episodes pairs, so its prior
/// aggregates its wins over all of them.
fn trajectory_pairs(
    store: &TrajectoryStore,
    n: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<PairRows>, LabelError> {
    let eps: Vec<(usize, usize)> = store
        .episodes
        .iter()
        .filter(|e| e.len >= 2)
        .map(|e| (e.start, e.len))
        .collect();
    let k = eps.len();
    let most = k * k.saturating_sub(1) / 2;
    if n > most {
        return Err(LabelError::TooFewTrajectories {
            episodes: k,
            pairs: n,
            most,
        });
    }
    let mut chosen: Vec<(usize, usize)> = Vec::with_capacity(n);
    if most <= 4 * n.max(1024) {
        // Few candidates: shuffle them all and take the first n.
        let mut all: Vec<(usize, usize)> = (0..k)
            .flat_map(|i| (i + 1..k).map(move |j| (i, j)))
            .collect();
        for i in 0..n {
            let j = rng.random_range(i..all.len());
            all.swap(i, j);
        }
        all.truncate(n);
        chosen = all;
    } else {
        let mut seen = std::collections::BTreeSet::new();
        while chosen.len() < n {
            let (i, j) = (rng.random_range(0..k), rng.random_range(0..k));
            if i != j && seen.insert((i.min(j), i.max(j))) {
                chosen.push((i, j));
            }
        }
    }
    Ok(chosen
        .into_iter()
        .map(|(i, j)| {
            if rng.random::<bool>() {
                [eps[i], eps[j]]
            } else {
                [eps[j], eps[i]]
            }
        })
        .collect())
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Labels `store` with scripted groups into a preference set.
pub fn label(
    store: &TrajectoryStore,
    spec: &LabelSpec,
) -> Result<(PreferenceSet, LabelStats), LabelError> {
    let rewards = store.rewards.as_ref().ok_or(LabelError::NoRewards)?;
    if spec.groups == 0
        || spec.rounds == 0
        || spec.voters == 0
        || spec.pairs == 0
        || spec.segment_len == 0
    {
        return Err(LabelError::Empty);
    }
    let noise: Vec<Noise> = match spec.noise.len() {
        1 => vec![spec.noise[0]; spec.groups],
        n if n == spec.groups => spec.noise.clone(),
        n => return Err(LabelError::NoiseCount(n, spec.groups)),
    };
    let l = spec.segment_len;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let pairs = match spec.unit {
        Unit::Segment => segment_pairs(store, l, spec.pairs, &mut rng)?,
        Unit::Trajectory => trajectory_pairs(store, spec.pairs, &mut rng)?,
    };
    let horizon = spec.horizon.filter(|_| spec.unit == Unit::Trajectory);
    let seg_ret = |(s, n): (usize, usize)| {
        match horizon {
            Some(h) => store.padded_return(s, n, h),
            None => store.segment_return(s, n),
        }
        .expect("pairs lie inside the store, which has rewards")
    };
    let rets: Vec<(f64, f64)> = pairs
        .iter()
        .map(|&[a, b]| (seg_ret(a), seg_ret(b)))
        .collect();
    let gaps: Vec<f64> = rets.iter().map(|(a, b)| a - b).collect();
    let gap_sd = {
        let m = gaps.iter().sum::<f64>() / gaps.len() as f64;
        (gaps.iter().map(|g| (g - m) * (g - m)).sum::<f64>() / gaps.len() as f64)
            .sqrt()
            .max(1e-12)
    };
    let mut all_rets: Vec<f64> = rets.iter().flat_map(|&(a, b)| [a, b]).collect();
    all_rets.sort_by(f64::total_cmp);
    let truth = |ra: f64, rb: f64| {
        if ra > rb {
            Vote::First
        } else if rb > ra {
            Vote::Second
        } else {
            Vote::Tie
        }
    };
    let flip = |v: Vote| match v {
        Vote::First => Vote::Second,
        Vote::Second => Vote::First,
        Vote::Tie => Vote::Tie,
    };

    let mut set = PreferenceSet::new(store.metadata.get("name").cloned(), IndexSpace::Raw);
    for (g, n) in noise.iter().enumerate() {
        set.add_group(Group {
            name: format!("scripted-{g}"),
            kind: GroupKind::Scripted,
            sources: vec![],
            note: n.describe(),
        })
        .expect("distinct names");
    }
    match spec.unit {
        Unit::Segment => set.metadata.insert("segment_len".into(), l.to_string()),
        Unit::Trajectory => set
            .metadata
            .insert("annotators/unit".into(), "trajectory".into()),
    };
    if let Some(h) = horizon {
        // Read back by `diagnostics::posteriors::segment_returns`, so the instruments score
        // episodes as the labels did.
        set.metadata.insert(HORIZON_KEY.into(), h.to_string());
    }
    set.metadata
        .insert("annotators/seed".into(), spec.seed.to_string());
    set.metadata
        .insert("annotators/voters".into(), spec.voters.to_string());
    set.metadata
        .insert("annotators/scheme".into(), spec.scheme.name().into());
    let mut stats = LabelStats {
        votes: vec![vec![0; spec.rounds]; spec.groups],
        against_truth: vec![vec![0; spec.rounds]; spec.groups],
        skipped: vec![vec![0; spec.rounds]; spec.groups],
    };
    for round in 0..spec.rounds {
        for (g, n) in noise.iter().enumerate() {
            if !spec.scheme.votes(g, spec.groups, round) {
                continue;
            }
            // Per-(round, group) stream, so adding a group does not change the others.
            let mut r = ChaCha8Rng::seed_from_u64(
                spec.seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(1 + (round * 1000 + g) as u64)),
            );
            let temp = match *n {
                Noise::Stochastic { lo, hi } => r.random_range(lo..=hi),
                _ => 1.0,
            };
            let gamma = match *n {
                Noise::Myopic { lo, hi } => r.random_range(lo..=hi),
                _ => 1.0,
            };
            let picked: Vec<bool> = match *n {
                Noise::Reversal { fraction, .. } => (0..pairs.len())
                    .map(|_| r.random::<f64>() < fraction)
                    .collect(),
                _ => vec![false; pairs.len()],
            };
            let skip_below = match *n {
                Noise::Skip { quantile } => {
                    all_rets[((all_rets.len() - 1) as f64 * quantile) as usize]
                }
                _ => f64::NEG_INFINITY,
            };
            for (p, &[a, b]) in pairs.iter().enumerate() {
                let (ra, rb) = rets[p];
                let t = truth(ra, rb);
                let seg = |(start, len): (usize, usize)| Segment {
                    start: start as u64,
                    len: len as u32,
                };
                let (sa, sb) = (seg(a), seg(b));
                if ra < skip_below && rb < skip_below {
                    stats.skipped[g][round] += spec.voters as u64;
                    continue;
                }
                for _ in 0..spec.voters {
                    let v = match *n {
                        Noise::None => t,
                        Noise::Reversal { rate, .. } => {
                            if picked[p] && r.random::<f64>() < rate {
                                flip(t)
                            } else {
                                t
                            }
                        }
                        Noise::Stochastic { .. } => {
                            if r.random::<f64>() < sigmoid((ra - rb) / (temp * gap_sd)) {
                                Vote::First
                            } else {
                                Vote::Second
                            }
                        }
                        Noise::Myopic { .. } => {
                            let disc = |(s, n): (usize, usize)| {
                                rewards[s..s + n]
                                    .iter()
                                    .enumerate()
                                    .map(|(i, &x)| gamma.powi((n - 1 - i) as i32) * x as f64)
                                    .sum::<f64>()
                            };
                            truth(disc(a), disc(b))
                        }
                        Noise::Mistake { eps } => {
                            if r.random::<f64>() < eps {
                                flip(t)
                            } else {
                                t
                            }
                        }
                        Noise::Equal { delta } => {
                            if (ra - rb).abs() < delta * gap_sd {
                                Vote::Tie
                            } else {
                                t
                            }
                        }
                        Noise::Skip { .. } => t,
                    };
                    stats.votes[g][round] += 1;
                    if v != t && v != Vote::Tie && t != Vote::Tie {
                        stats.against_truth[g][round] += 1;
                    }
                    set.add_vote(sa, sb, g as u16, round as u16, v, 1)
                        .expect("valid group");
                }
            }
        }
    }
    Ok((set, stats))
}
