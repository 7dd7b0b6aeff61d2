//! Command-line definition (clap). Every subcommand's help ends with an example.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

/// uapa — uncertainty-aware preference alignment of diffusion policies.
///
/// Reads offline RL datasets (D4RL, robomimic) and preference labels from many annotator
/// groups (Uni-RLHF, Preference Transformer), and turns them into one data model.
#[derive(Debug, Parser)]
#[command(name = "uapa", version, propagate_version = true)]
#[command(after_help = "Start with `uapa inspect <file or folder>` to see what a file holds.")]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Detect a file's format and summarise it (episodes, lengths, returns, label counts).
    #[command(after_help = "\
Examples:
  uapa inspect hopper-medium-replay-v2.hdf5
  uapa inspect ../shared/fixtures/clean_offline_rlhf/crowdsource_human_labels/hopper-medium-replay-v2_human_labels
  uapa inspect labels/ --dataset hopper-medium-replay-v2.hdf5   # also check indices fit
  uapa inspect demo.hdf5 --json | jq .episodes")]
    Inspect {
        /// A D4RL or robomimic .hdf5 file, a preference set (.json), or a folder / file of
        /// Uni-RLHF or Preference-Transformer labels.
        path: PathBuf,
        /// Print the summary as JSON (for scripts).
        #[arg(long)]
        json: bool,
        /// Check that every labelled segment lies inside this dataset.
        #[arg(long, value_name = "HDF5")]
        dataset: Option<PathBuf>,
    },
    /// Export a dataset or preference labels as a Parquet or CSV table.
    #[command(after_help = "\
Examples:
  uapa export hopper-medium-replay-v2.hdf5 --to transitions.parquet
  uapa export hopper-medium-replay-v2.hdf5 --to episodes.csv --table episodes
  uapa export labels/ --to votes.csv")]
    Export {
        /// What to export (same inputs as `inspect`).
        path: PathBuf,
        /// Output file; `.parquet` or `.csv` picks the format.
        #[arg(long, value_name = "FILE")]
        to: PathBuf,
        /// Which table (default: transitions for datasets, votes for labels).
        #[arg(long, value_enum)]
        table: Option<Table>,
    },
    /// Import label files as annotator groups of one preference set (a uapa .json file).
    #[command(after_help = "\
Each input becomes one group; pairs over the same two segments are merged, so groups can be
compared where they labelled the same pairs.

Examples:
  uapa import crowd_labels/ scripted_labels/ --out hopper.prefs.json
  uapa import pt/hopper-medium-replay-v2 --group pt --round 1 --out hopper.prefs.json --append")]
    Import {
        /// Label folders or files (Uni-RLHF, Preference Transformer) or preference sets.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Where to write the preference set.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Group name for a single input (default: the format's name).
        #[arg(long)]
        group: Option<String>,
        /// Round to file the votes under.
        #[arg(long, default_value_t = 0)]
        round: u16,
        /// Segment length, overriding what the file names say.
        #[arg(long)]
        segment_len: Option<u32>,
        /// Add to the existing set at --out instead of replacing it.
        #[arg(long)]
        append: bool,
    },
}

/// Tables `uapa export` can write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Table {
    /// One row per transition (datasets).
    Transitions,
    /// One row per episode (datasets).
    Episodes,
    /// One row per pair, votes summed (labels).
    Pairs,
    /// One row per pair, group and round (labels).
    Votes,
}
