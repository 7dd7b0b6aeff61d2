//! # uapa-core
//!
//! The domain library of the uapa workbench for uncertainty-aware preference alignment of
//! diffusion policies (Diff-UAPA). The top level reads as the flow of Algorithm 1, one wing
//! (folder) per stage, each importing only the wings before it:
//!
//! | wing | holds | imports |
//! |---|---|---|
//! | [`data`] | the model: trajectory store, preference sets (votes per group and round), DataFrame views | nothing of the crate |
//! | [`io`] | readers and writers (D4RL, label pickles, robomimic, preference-set JSON, tables), format detection and summaries | `data` |
//! | [`labels`] | scripted annotator groups, the hand-labelling session | `data`, `io` |
//! | [`diagnostics`] | agreement, posteriors, suspects, queries of a preference set | `data` |
//! | [`envs`] | MuJoCo and worker environments, rollouts, dataset and demo generation | `data`, `io` |
//! | [`policy`] | compute backend, ε-networks, DDPM/DDIM, BC training, evaluation | the above |
//! | [`prior`] | the Beta prior: ELBO, special functions, f_ξ | the above |
//! | [`align`] | Diff-UAPA and baselines: losses, training, the round protocol | the above |
//! | [`run`] | pipeline stages, run directories, experiment grids, Slurm, configs | the above |
//! | [`report`] | figures, tables, reports, rerun recordings, evcxr display | the above |
//!
//! The model sits below the readers because every reader builds it (a reader of D4RL files
//! returns a [`TrajectoryStore`]); data still *flows* from files (`io`) into the model.
//! `core/tests/layout.rs` checks the order, that no two files import each other in a
//! circle, and that files stay small.
//!
//! The crate knows nothing of any user interface; the `uapa` binary is a thin layer over it.

// In the flow's order (blank lines keep rustfmt from sorting them).
pub mod data;

pub mod io;

pub mod labels;

pub mod diagnostics;

pub mod envs;

pub mod policy;

pub mod prior;

pub mod align;

pub mod run;

pub mod report;

pub use data::prefs::PreferenceSet;
pub use data::store::TrajectoryStore;
pub use io::{ReadError, ReadResult};
