//! Preference alignment of a policy against a frozen reference (paper §4): Diff-CPL,
//! Diff-UAPA and the baselines, over iterative rounds.
//!
//! May import: every wing below it ([`crate::data`] … [`crate::prior`]), never
//! [`crate::run`] or [`crate::report`].
//!
//! # Choices and deviations (paper, then the public code)
//!
//! - **Windows for time steps.** Eq. 11 sums ε-errors over the steps of a segment; a chunked
//!   diffusion policy predicts H-step chunks, so a segment is cut into windows every
//!   `stride` steps (BC's window layout) and Σ_t γ^t becomes Σ_w γ^{s_w} over window starts.
//!   The error of a window sums over its H × A chunk elements (‖·‖²₂ of the paper).
//! - **Ā is the mean** over the preference set (Eq. 13). Computing it exactly needs a pass
//!   over every segment per step; we blend the batch mean (with gradient) with a moving
//!   average of earlier batch means (no gradient), reset every round (`AbarMode::Ema`,
//!   tested to track the set mean with less spread than one batch). The public code sums
//!   over the batch instead (`abar = "sum"`); `"batch"` uses the batch mean alone.
//! - **Each segment keeps its own prior.** Priors are indexed by segment id, so swapping the
//!   roles of winner and loser never swaps their (α_τ, β_τ) (the public code loses this).
//! - **The ELBO's loser term** "−E log φ(τ^l)" of Eq. 17 is read as the loser's Bernoulli
//!   likelihood E log(1 − φ) (see `prior::elbo`).
//! - **The prior loss includes the Beta normaliser** ln B(α+1, β+1): a constant for θ, kept so
//!   the reported value is a true negative log density. Its weight is `prior_weight` (1 in
//!   the paper).
//! - **Votes and ties enter as soft labels**: y = share of the round's votes for the first
//!   segment, ties counting ½ for each (`ties = "half"`) or left out (`"drop"`).
//! - **Who labels a round** (issue 21, difference 1). Def. 3.1 has round n labelled by one
//!   group: `label.scheme = "group-per-round"` (`uapa label --scheme`), one label per pair
//!   per round, ~10 % of them wrong under `reversal:0.2:0.5`, and the paper presets' choice.
//!   The default `"all-groups"` has every group vote in every round, so y averages 4 groups'
//!   votes and its majority is almost never wrong (the prior then has little disagreement to
//!   model). Tested in `core/tests/generation.rs`.
//! - **What a prior is about** (issue 21, difference 2). App. D.4 pairs whole rollouts, so a
//!   trajectory's Beta prior aggregates its wins over all its comparisons: `label.unit =
//!   "trajectory"` (`uapa label --unit`) makes each episode one segment of the set, in ~2·pairs
//!   / episodes pairs, cut into windows at the stride by the loss. The default `"segment"`
//!   draws two random windows per pair, so ~99 % of segments sit in one pair and a prior only
//!   repeats its own pair's votes. Tested in `core/tests/generation.rs`. Whole episodes are
//!   long for the prior's transformer: `prior_max_tokens` reads a segment at every
//!   ⌈len / budget⌉-th step (0, the default: every step; tested in `prior/model.rs`).
//! - **What "return" means for a manipulation episode.** The paper compares trajectories by
//!   return; our manipulation episodes end at their success (as robomimic's demos do), so
//!   the plain sum of robosuite's shaped rewards grows with the time taken: on Lift rollouts
//!   of the reference every failure outscored every success. Whole-episode labels of a
//!   manipulation task therefore score a success as if its last reward were held to the
//!   horizon (`TrajectoryStore::padded_return`, `uapa label --horizon`; the set records
//!   `annotators/horizon` and the instruments read it). Our choice, not the paper's text;
//!   tested in `core/tests/generation.rs`.
//! - **The reference** is BC on the whole dataset (the preference segments are a subset of
//!   it); Algorithm 1 says BC on D_pref.
//! - **Baselines.** Diffusion-DPO uses the per-window mean of the error differences,
//!   undiscounted; FKPD adds θ's ε-prediction loss on the segments' own actions as its
//!   forward-KL estimate (weight `fkpd_weight`); BET-* replace ε-errors by the
//!   log-likelihood ratio of a Gaussian-mixture chunk policy (CPL's form, scale α).
//! - **Prior strength** (issue 21, difference 3). Eq. 16 adds the prior terms at weight 1
//!   with the fitted (α_τ, β_τ) as they are; with 16 votes a pair the ELBO prior is about
//!   Beta(15, 3), whose gradient (α+β)σ(z) − α is ~13–18× the likelihood's: a tight
//!   per-segment trust region. That is the default (`prior_scaling = "none"`,
//!   `prior_weight = 1`). The public code squashes the density's parameters into [1, 3]
//!   and weights the term 0.25: `prior_scaling = "range:1:3"` (simplified to one affine map
//!   of all segments' parameters) with `prior_weight = 0.25`; `"total:K"` caps α_τ + β_τ at
//!   K keeping the prior mean. See `scaling.rs`; tested against independent numbers in
//!   `core/tests/align_loss.rs`.
//! - **Equal push on winner and loser** (issue 21, difference 4). Eq. 11 is symmetric in the
//!   two advantages (`loser_weight = 1`, the paper and the public code). `loser_weight = κ`
//!   < 1 uses −log σ(A_w − κ·A_l), so the loser's ε-error is driven up κ times as hard as the
//!   winner's is driven down: a stability option against the drift of an unbounded loser
//!   term (κ = 0 only raises winners). Tested (values and finite differences) in
//!   `core/tests/align_loss.rs`.
//! - **θ's live weights** are evaluated after each round by default (the paper is silent;
//!   no EMA during alignment). `ema = true` evaluates an exponential moving average of θ
//!   instead, as the public code does: BC's schedule (Chi et al.'s `EMAModel`, decay
//!   1 − (1 + k)^(−¾) up to 0.9999) over the run's global step k, starting at the reference
//!   and carried across rounds; it is checkpointed per round beside θ
//!   (`checkpoints/theta-ema-r<k>.bpk`) so a resumed run continues it exactly. Advantages,
//!   margins and the optimisation itself stay θ's. Tested in `core/tests/align_protocol.rs`.
//! - The learning rate restarts (warm-up + cosine) every round.
//! - **Sharded steps** (not a deviation; issue 22). `shards` splits a step's pairs over
//!   threads, each with its own autodiff graph; the one coupling, Ā, is exchanged between
//!   the forward and the backward so the summed gradient is the unsharded one (`shard.rs`,
//!   tested against one shard in `core/tests/align_shard.rs`). Results depend on the count
//!   through float rounding only.

pub mod data;
pub mod drift;
pub mod forward;
pub mod instruments;
pub mod loss;
pub mod method;
pub mod protocol;
pub mod quality;
pub mod scaling;
pub mod shard;
pub mod terms;
pub mod train;
