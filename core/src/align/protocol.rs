//! The iterative protocol (Def. 3.1, §5): R rounds, each aligning θ on that round's votes,
//! the learning rate reset every round, the reference fixed; the Beta prior estimated once
//! on all votes (-C) or every round on the votes so far (-I).

use serde::{Deserialize, Serialize};

use super::data::{counts_in_rounds, round_pairs};
use super::method::{AlignConfig, PriorKind, PriorVariant};
use super::train::{Aligner, NonFinite, Reference, Terms};
use crate::data::prefs::PreferenceSet;
use crate::envs::locomotion::EnvError;
use crate::envs::EnvKind;
use crate::policy::eval::Evaluation;
use crate::policy::segments::SegmentWindows;
use crate::prior::comparator::{fit_comparator, ComparatorConfig};
use crate::prior::model::{
    predict_prior, train_prior, BetaPriorConfig, BetaPriorNet, PriorTrainConfig,
};

/// Ties count half a win and half a loss in the prior's vote counts.
const TIE_WEIGHT: f64 = 0.5;

/// Something the protocol reports while it runs.
pub enum Event<'a> {
    /// The prior of a round was estimated (per-segment (α, β)); `losses` of its fit if any.
    Prior {
        /// Round.
        round: usize,
        /// The fit's loss curve (empty for counts / uniform).
        losses: &'a [f32],
        /// The ELBO network, when the prior is `elbo` (saved for -I resumes).
        net: Option<&'a BetaPriorNet>,
    },
    /// An optimiser step finished.
    Step {
        /// Round.
        round: usize,
        /// Step within the round.
        step: usize,
        /// Its loss terms.
        terms: &'a Terms,
        /// Its learning rate.
        lr: f64,
    },
    /// A round finished.
    Round {
        /// Its results.
        result: &'a RoundResult,
        /// θ's live weights after it (to checkpoint and resume from).
        theta: &'a Reference,
        /// The moving average of θ after it, when `align.ema` (the evaluated policy).
        ema: Option<&'a Reference>,
    },
    /// A state of the evaluation rollouts after a round.
    Frame {
        /// Round.
        round: usize,
        /// The state.
        frame: crate::envs::Frame<'a>,
    },
}

/// Per-pair results after a round.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairResult {
    /// Pair id in the set.
    pub pair: u32,
    /// Share of this round's votes for the first segment (ties as configured).
    pub y: f32,
    /// Regret margin A(first) − A(second) under the round's θ.
    pub margin: f64,
    /// The margin's sign disagrees with the majority of the round's votes.
    pub contradicts: bool,
}

/// What one round produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RoundResult {
    /// Round index.
    pub round: usize,
    /// Pairs aligned on.
    pub pairs: usize,
    /// Mean loss terms over the round's last 10 % of steps.
    pub terms: Terms,
    /// The prior (α_τ, β_τ) per segment used in the round.
    pub priors: Vec<(f64, f64)>,
    /// Implicit advantage A(τ) per segment after the round.
    pub advantages: Vec<f64>,
    /// The running Ā estimate at the round's end (`abar = "ema"`; absent in older runs).
    #[serde(default)]
    pub abar_running: Option<f64>,
    /// Per pair of the round.
    pub margins: Vec<PairResult>,
    /// Evaluation in MuJoCo after the round, when asked for.
    pub eval: Option<Evaluation>,
}

/// Why a protocol run stopped.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// A loss became NaN or infinite.
    #[error(transparent)]
    NonFinite(#[from] NonFinite),
    /// Evaluation failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The set has no votes to align on.
    #[error("the preference set has no votes in round {0}")]
    NoVotes(usize),
}

/// A fresh ELBO prior network for `data` (seeded by `cfg.seed`).
pub fn prior_net(cfg: &AlignConfig, data: &SegmentWindows) -> BetaPriorNet {
    BetaPriorConfig::new(data.obs_dim + data.act_dim, data.max_len.max(1))
        .with_width(cfg.prior_width)
        .with_heads(cfg.prior_heads)
        .with_layers(cfg.prior_layers)
        .init_seeded(&crate::policy::backend::device(), cfg.seed ^ 0xB7A)
}

/// Estimates the per-segment prior for `round`; `prev` carries the ELBO network across
/// rounds for -I.
pub fn estimate_prior(
    cfg: &AlignConfig,
    set: &PreferenceSet,
    data: &SegmentWindows,
    round: u16,
    prev: Option<BetaPriorNet>,
) -> (Vec<(f64, f64)>, Option<BetaPriorNet>, Vec<f32>) {
    let (won, lost) = match cfg.variant {
        PriorVariant::Once => counts_in_rounds(set, |_| true, TIE_WEIGHT),
        PriorVariant::Incremental => counts_in_rounds(set, |r| r <= round, TIE_WEIGHT),
    };
    match cfg.prior {
        PriorKind::Uniform => (vec![(1.0, 1.0); data.segments], None, vec![]),
        PriorKind::Counts => (
            won.iter()
                .zip(&lost)
                .map(|(w, l)| (1.0 + w, 1.0 + l))
                .collect(),
            None,
            vec![],
        ),
        PriorKind::Elbo => {
            let net = prev.unwrap_or_else(|| prior_net(cfg, data));
            let tc = PriorTrainConfig::new()
                .with_steps(cfg.prior_steps)
                .with_batch(cfg.prior_batch)
                .with_lr(cfg.prior_lr)
                .with_seed(cfg.seed ^ ((round as u64) << 8))
                .with_max_tokens(cfg.prior_max_tokens)
                .with_shards(cfg.shards);
            let (net, losses) = train_prior(net, data, &won, &lost, &tc);
            (
                predict_prior(&net, data, cfg.prior_max_tokens),
                Some(net),
                losses,
            )
        }
        PriorKind::Comparator => {
            let rounds: Vec<u16> = match cfg.variant {
                PriorVariant::Once => set.rounds(),
                PriorVariant::Incremental => {
                    set.rounds().into_iter().filter(|&r| r <= round).collect()
                }
            };
            let cc = ComparatorConfig::new()
                .with_steps(cfg.prior_steps)
                .with_lr(cfg.prior_lr)
                .with_seed(cfg.seed ^ 0xC0);
            let (priors, losses) = fit_comparator(set, data, &rounds, &cc);
            (priors, None, losses)
        }
    }
}

/// Where a resumed protocol continues: the results of the finished rounds, θ after the last
/// of them and (for `elbo` priors) the prior network after it.
pub struct Resume {
    /// Finished rounds, in order.
    pub done: Vec<RoundResult>,
    /// θ after the last finished round.
    pub theta: Reference,
    /// The moving average of θ after it, when `align.ema`.
    pub ema: Option<Reference>,
    /// The ELBO network after the last finished round (needed by -I).
    pub prior_net: Option<BetaPriorNet>,
}

/// How θ is evaluated after each round of a protocol run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundEval {
    /// The environment the episodes run in.
    pub env: EnvKind,
    /// Episodes after every round (0: no evaluation).
    pub episodes: usize,
    /// Seed of the evaluation episodes (the same episodes every round).
    pub seed: u64,
    /// `(round, episodes)`: another count for one round, the run's last (a study reports
    /// the last round's success rate and needs many episodes there, not in every round).
    pub last: Option<(usize, usize)>,
}

impl RoundEval {
    /// `episodes` episodes from `seed` after every round.
    pub fn every(env: EnvKind, episodes: usize, seed: u64) -> Self {
        RoundEval {
            env,
            episodes,
            seed,
            last: None,
        }
    }

    /// The episodes after round `r`.
    pub fn episodes_after(&self, r: usize) -> usize {
        match self.last {
            Some((round, n)) if round == r => n,
            _ => self.episodes,
        }
    }
}

/// Runs the protocol on the rounds of `set` (at most `rounds`), reporting through `on`.
/// With `eval` θ is evaluated in MuJoCo after every round.
pub fn run_protocol(
    reference: Reference,
    set: &PreferenceSet,
    data: SegmentWindows,
    cfg: &AlignConfig,
    rounds: usize,
    eval: Option<RoundEval>,
    on: impl FnMut(Event<'_>),
) -> Result<Vec<RoundResult>, ProtocolError> {
    run_protocol_from(reference, set, data, cfg, rounds, eval, None, on)
}

/// [`run_protocol`], continuing after the rounds of `resume` when given. Every step's
/// randomness depends only on (seed, round, step) and the optimiser and Ā restart each
/// round, so a resumed run equals an uninterrupted one.
#[allow(clippy::too_many_arguments)]
pub fn run_protocol_from(
    reference: Reference,
    set: &PreferenceSet,
    data: SegmentWindows,
    cfg: &AlignConfig,
    rounds: usize,
    eval: Option<RoundEval>,
    resume: Option<Resume>,
    mut on: impl FnMut(Event<'_>),
) -> Result<Vec<RoundResult>, ProtocolError> {
    let (mut al, mut out, mut prior_net) = match resume {
        Some(r) => {
            let mut al = Aligner::with_theta(reference, &r.theta, data, cfg.clone());
            if let Some(e) = &r.ema {
                al.set_ema(e);
            }
            (al, r.done, r.prior_net)
        }
        None => (Aligner::new(reference, data, cfg.clone()), Vec::new(), None),
    };
    let set_rounds = set.rounds();
    let first = out.len();
    let mut priors = out.last().map(|r| r.priors.clone()).unwrap_or_default();
    if !priors.is_empty() {
        al.set_priors(&priors);
    }
    // -C fits once, before round 0: a resume after it reuses the saved priors.
    for (r, &round) in set_rounds.iter().enumerate().take(rounds).skip(first) {
        let pairs = round_pairs(set, round, cfg.ties);
        if pairs.is_empty() {
            return Err(ProtocolError::NoVotes(round as usize));
        }
        let triples: Vec<(usize, usize, f32)> = pairs
            .iter()
            .map(|&(p, y)| {
                let pr = set.pairs[p as usize];
                (pr.a as usize, pr.b as usize, y)
            })
            .collect();
        if cfg.method.uses_prior() && (r == 0 || cfg.variant == PriorVariant::Incremental) {
            let (p, net, losses) = estimate_prior(cfg, set, al.data(), round, prior_net.take());
            prior_net = net;
            // What the alignment uses, and what the round results record.
            priors = cfg.prior_scaling.apply(&p);
            al.set_priors(&priors);
            on(Event::Prior {
                round: r,
                losses: &losses,
                net: prior_net.as_ref(),
            });
        }
        al.start_round(r);
        let mut tail = Vec::new();
        for k in 0..cfg.steps {
            let lr = cfg.lr_at(k);
            let t = al.train_step(&triples)?;
            on(Event::Step {
                round: r,
                step: k,
                terms: &t,
                lr,
            });
            if k + (cfg.steps / 10).max(1) >= cfg.steps {
                tail.push(t);
            }
        }
        let adv = al.advantages(cfg.seed ^ 0xADD ^ r as u64, 1);
        let margins = triples
            .iter()
            .zip(&pairs)
            .map(|(&(a, b, y), &(p, _))| {
                let m = adv[a] - adv[b];
                PairResult {
                    pair: p,
                    y,
                    margin: m,
                    contradicts: y != 0.5 && ((m > 0.0) != (y > 0.5)),
                }
            })
            .collect();
        let eval = match eval {
            Some(e) if e.episodes_after(r) > 0 => Some(al.policy().evaluate_observed(
                e.env,
                e.episodes_after(r),
                e.seed,
                &mut |frame| on(Event::Frame { round: r, frame }),
            )?),
            _ => None,
        };
        let res = RoundResult {
            round: r,
            pairs: pairs.len(),
            terms: mean_terms(&tail),
            priors: if cfg.method.uses_prior() {
                priors.clone()
            } else {
                vec![]
            },
            advantages: adv,
            abar_running: al.abar_running(),
            margins,
            eval,
        };
        on(Event::Round {
            result: &res,
            theta: &al.live(),
            ema: al.ema(),
        });
        out.push(res);
    }
    Ok(out)
}

fn mean_terms(ts: &[Terms]) -> Terms {
    let n = ts.len().max(1) as f64;
    let mut m = Terms::default();
    for t in ts {
        m.total += t.total / n;
        m.mle += t.mle / n;
        m.prior += t.prior / n;
        m.bc += t.bc / n;
        m.abar += t.abar / n;
        m.mean_abs_advantage += t.mean_abs_advantage / n;
        m.saturated += t.saturated / n;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_named_last_round_gets_its_own_episode_count() {
        let e = RoundEval {
            last: Some((3, 50)),
            ..RoundEval::every(EnvKind::Lift, 10, 42)
        };
        let n: Vec<usize> = (0..5).map(|r| e.episodes_after(r)).collect();
        assert_eq!(n, vec![10, 10, 10, 50, 10]);
        assert_eq!(
            RoundEval::every(EnvKind::Lift, 10, 42).episodes_after(3),
            10
        );
    }
}
