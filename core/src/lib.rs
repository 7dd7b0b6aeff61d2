//! # uapa-core
//!
//! The domain library of the uapa workbench for uncertainty-aware preference alignment of
//! diffusion policies (Diff-UAPA). Data flows one way:
//!
//! [`io`] (D4RL, label pickles, robomimic) → [`store`] (trajectories) → [`prefs`] (pairs,
//! votes per group and round) → [`frames`] (polars tables) and [`inspect`] (summaries).
//!
//! The crate knows nothing of any user interface; the `uapa` binary is a thin layer over it.

pub mod align;
pub mod annotators;
pub mod backend;
pub mod config;
pub mod datasets;
pub mod demos;
pub mod diagnostics;
pub mod display;
pub mod envs;
pub mod experiment;
pub mod follow;
pub mod frames;
pub mod inspect;
pub mod io;
pub mod labeling;
pub mod pipeline;
pub mod policy;
pub mod prefs;
pub mod prior;
#[cfg(feature = "rerun")]
pub mod record;
pub mod report;
pub mod run;
pub mod sim;
pub mod slurm;
pub mod store;

pub use io::{ReadError, ReadResult};
pub use prefs::PreferenceSet;
pub use store::TrajectoryStore;
