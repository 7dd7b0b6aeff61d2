//! The arguments of the commands that train: `uapa train`, `uapa bc`, and the recording
//! options they (and `experiment`, `eval`, `label`) share.

use std::path::PathBuf;

/// Recording options shared by `bc`, `train`, `experiment`, `eval` and `label`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RecordArgs {
    /// Also write a rerun recording (.rrd) of losses, per-round distributions, rollouts and
    /// pairs; open it with `rerun FILE` (pip install rerun-sdk==0.36.3).
    #[arg(long, value_name = "FILE.rrd", help_heading = "Recording")]
    pub rerun: Option<PathBuf>,
    /// Stream the recording to a rerun viewer instead (the one running, or a new `rerun`
    /// from PATH).
    #[arg(long, conflicts_with = "rerun", help_heading = "Recording")]
    pub rerun_spawn: bool,
    /// Episodes of every evaluation to record (the first ones).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 2,
        help_heading = "Recording"
    )]
    pub rerun_episodes: usize,
    /// Pairs to record as time series with their votes (`label`; the first ones).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 50,
        help_heading = "Recording"
    )]
    pub rerun_pairs: usize,
}

/// Arguments of `uapa train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Recording.
    #[command(flatten)]
    pub record: RecordArgs,
    /// Config (TOML).
    #[arg(long, value_name = "TOML")]
    pub config: PathBuf,
    /// Run directory to write.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Method: diff-uapa, diff-cpl, dpo, fkpd, bet-uapa, bet-cpl or bet-dpo [config: align.method].
    #[arg(long)]
    pub method: Option<String>,
    /// Seed of the BC reference and the alignment [config: align.seed].
    #[arg(long)]
    pub seed: Option<u64>,
    /// A D4RL-layout dataset instead of generated data [config: data.dataset].
    #[arg(long, value_name = "HDF5")]
    pub dataset: Option<PathBuf>,
    /// Label files or folders (Uni-RLHF, Preference Transformer, preference sets) instead of
    /// scripted labels [config: data.labels].
    #[arg(long, value_name = "PATH", num_args = 1..)]
    pub labels: Vec<PathBuf>,
    /// Cache of generated data, labels and BC references [default: <out>/inputs].
    #[arg(long, value_name = "DIR")]
    pub work: Option<PathBuf>,
    /// Stop after this many more rounds, leaving a run that the same command continues
    /// (for time-sliced jobs). Rerunning with the same settings always resumes after the
    /// last finished round.
    #[arg(long, value_name = "N")]
    pub stop_after_round: Option<usize>,
}

/// Arguments of `uapa bc`.
#[derive(Debug, clap::Args)]
pub struct BcArgs {
    /// Recording.
    #[command(flatten)]
    pub record: RecordArgs,
    /// A dataset: D4RL layout, or robomimic (e.g. from `uapa datasets generate lift`).
    #[arg(long, value_name = "HDF5")]
    pub dataset: PathBuf,
    /// The environment the data comes from (for evaluation): halfcheetah, hopper, lift, can,
    /// square, transport or kitchen.
    #[arg(long)]
    pub env: String,
    /// Run directory to write.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Settings (TOML with BcConfig fields; missing fields take the quick preset's values).
    #[arg(long, value_name = "TOML")]
    pub config: Option<PathBuf>,
    /// ε-network: mlp, film-mlp, unet or transformer [config: net; default mlp].
    #[arg(long)]
    pub net: Option<String>,
    /// What the network predicts: epsilon or sample (x₀) [config: prediction; default
    /// epsilon].
    #[arg(long)]
    pub prediction: Option<String>,
    /// Optimiser steps [config: steps; default 2000].
    #[arg(long)]
    pub steps: Option<usize>,
    /// Batch size [config: batch; default 256].
    #[arg(long)]
    pub batch: Option<usize>,
    /// Peak learning rate [config: lr; default 1e-3].
    #[arg(long)]
    pub lr: Option<f64>,
    /// Seed of weights, batches and noise [config: seed; default 42].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Evaluate this many episodes after training (0: skip).
    #[arg(long, default_value_t = 5)]
    pub eval_episodes: usize,
    /// Write a resumable checkpoint every this many steps.
    #[arg(long, default_value_t = 500)]
    pub checkpoint_every: usize,
    /// Stop after this many steps in this invocation, leaving a resumable run (for time-sliced
    /// jobs, e.g. on Slurm).
    #[arg(long)]
    pub stop_after: Option<usize>,
    /// Continue a stopped run from its last checkpoint (same dataset and settings); the
    /// result is identical to an uninterrupted run.
    #[arg(long)]
    pub resume: bool,
    /// Learning curve: evaluate the policy being trained every this many steps (and at the
    /// last), one line of curve.jsonl each: success or return, loss on fixed windows,
    /// training wall and CPU seconds (0: no curve).
    #[arg(long, default_value_t = 0, value_name = "STEPS")]
    pub eval_every: usize,
    /// Episodes of each learning-curve evaluation (the studies use ≥ 50).
    #[arg(long, default_value_t = 50, value_name = "N")]
    pub curve_episodes: usize,
    /// Hold the dataset's last K episodes out of training; the curve's loss is measured on
    /// them (0: on a fixed sample of the training windows).
    #[arg(long, default_value_t = 0, value_name = "K")]
    pub holdout_episodes: usize,
}
