//! The followed run directory: what `uapa train` / `uapa bc` have written so far (metrics,
//! status, round evaluations and instruments, a BC run's learning curve), re-read as it grows.

use std::path::{Path, PathBuf};

use uapa_core::run::dir::{Metric, Status};
use uapa_core::run::follow::{self, EvalSummary, MetricsTail, RunInputs};

/// A run directory followed while it is written: each [`RunView::refresh`] reads only the
/// metric lines appended since the last one, plus the small status and round files.
#[derive(Debug, Clone, Default)]
pub struct RunView {
    /// The directory.
    pub dir: PathBuf,
    /// Its config.
    pub inputs: RunInputs,
    /// Every metric so far.
    pub metrics: Vec<Metric>,
    /// Latest status.
    pub status: Option<Status>,
    /// Per-round evaluations.
    pub evals: Vec<EvalSummary>,
    /// Per-round instruments (label flip rate, prior quality, Ā).
    pub quality: Vec<uapa_core::align::quality::RoundQuality>,
    /// The learning curve of a BC run (`uapa bc --eval-every`), empty otherwise.
    pub curve: Vec<uapa_core::policy::curve::CurvePoint>,
    tail: MetricsTail,
    rounds_seen: Option<(usize, bool)>,
}

impl RunView {
    /// Starts following `dir` (nothing read yet).
    pub fn new(dir: &Path) -> Self {
        RunView {
            dir: dir.to_path_buf(),
            ..Default::default()
        }
    }

    /// Reads what is new. Returns the regret margins (pair, margin, contradicts) of the
    /// last round written when a round was added since the previous call.
    pub fn refresh(&mut self) -> Option<Vec<(u32, f64, bool)>> {
        let poll = self.tail.poll(&self.dir).unwrap_or_default();
        if poll.reset {
            self.metrics.clear();
        }
        self.metrics.extend(poll.metrics);
        self.status = follow::read_status(&self.dir).or(self.status.take());
        self.evals = follow::round_evals(&self.dir);
        self.quality = follow::round_qualities(&self.dir);
        // A few lines, one per evaluation: cheap to read every tick.
        self.curve =
            uapa_core::policy::curve::read_curve(&self.dir.join("curve.jsonl"), usize::MAX);
        // config.toml, results.json and the round files change only when a round ends or
        // the run finishes: read them then, not every tick.
        let seen = (
            self.evals.len(),
            self.status.as_ref().is_some_and(|s| s.finished),
        );
        if self.rounds_seen == Some(seen) {
            return None;
        }
        self.rounds_seen = Some(seen);
        if let Ok(i) = RunInputs::read(&self.dir) {
            self.inputs = i;
        }
        let n = seen.0;
        (0..n.max(1))
            .rev()
            .find_map(|r| follow::read_round(&self.dir, r))
            .map(|rf| {
                rf.pairs
                    .iter()
                    .map(|p| (p.pair, p.margin, p.contradicts))
                    .collect()
            })
    }
}
