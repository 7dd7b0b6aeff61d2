//! What the pipeline reports while it runs ([`Progress`]) and why it stops
//! ([`PipelineError`]).

use std::path::Path;

use crate::align::protocol::RoundResult;

/// Why the pipeline stopped.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Reading or writing a file.
    #[error(transparent)]
    Read(#[from] crate::io::ReadError),
    /// Preference set problems.
    #[error(transparent)]
    Prefs(#[from] crate::data::prefs::PrefError),
    /// Dataset generation.
    #[error(transparent)]
    Dataset(#[from] crate::envs::datasets::DatasetError),
    /// Labelling.
    #[error(transparent)]
    Label(#[from] crate::labels::annotators::LabelError),
    /// The protocol.
    #[error(transparent)]
    Protocol(#[from] crate::align::protocol::ProtocolError),
    /// Evaluation.
    #[error(transparent)]
    Env(#[from] crate::envs::locomotion::EnvError),
    /// A setting is wrong.
    #[error("{0}")]
    Config(String),
}

/// Progress of the long steps, for progress bars.
pub enum Progress<'a> {
    /// A phase begins with `of` units of work.
    Phase {
        /// Name.
        name: &'a str,
        /// Units.
        of: usize,
    },
    /// `done` units of the current phase are finished; `msg` summarises.
    Tick {
        /// Done.
        done: usize,
        /// Short message.
        msg: String,
    },
    /// A line worth printing.
    Line(String),
    /// An alignment step finished (for recordings; progress bars use `Tick`).
    Step {
        /// Round.
        round: usize,
        /// Step over all rounds.
        step: usize,
        /// Its loss terms.
        terms: &'a crate::align::train::Terms,
        /// Its learning rate.
        lr: f64,
    },
    /// A round finished and was written to the run directory.
    Round {
        /// Its results (advantages, margins, evaluation).
        result: &'a RoundResult,
        /// Step over all rounds at its end.
        step: usize,
    },
    /// A state of an evaluation rollout: after round `round`, or of the reference policy
    /// before alignment when `None`.
    Frame {
        /// Round.
        round: Option<usize>,
        /// The state.
        frame: crate::envs::Frame<'a>,
    },
    /// An event of one cell of an experiment (forwarded by [`crate::run::experiment`]).
    Cell {
        /// The cell's name (its folder under `cells/`).
        name: &'a str,
        /// What happened in it.
        event: &'a Progress<'a>,
    },
}

impl Progress<'_> {
    /// Whether this is a structured event for recordings (`Step`, `Round`, `Frame`), which an
    /// experiment forwards inside [`Progress::Cell`].
    pub fn is_structured(&self) -> bool {
        matches!(
            self,
            Progress::Step { .. } | Progress::Round { .. } | Progress::Frame { .. }
        )
    }
}

/// A checkpoint of a run directory that cannot be read back when resuming.
pub(super) fn unreadable_checkpoint(p: &Path, e: String) -> crate::io::ReadError {
    crate::io::ReadError::Value {
        path: p.to_path_buf(),
        key: "/".into(),
        detail: e,
        hint: "delete the run directory to start over".into(),
    }
}
