//! Stage 4, the Beta prior: fitted inside each round by [`crate::align::protocol`] (the ELBO
//! network of Eq. 17, or counts); here its network is checkpointed per fit and read back
//! when a run resumes, so a resumed -I run continues from the same prior.

use burn::module::Module;

use super::events::{unreadable_checkpoint, PipelineError, Progress};
use super::settings::TrainConfig;
use crate::align::method::{PriorKind, PriorVariant};
use crate::policy::segments::SegmentWindows;
use crate::prior::model::BetaPriorNet;
use crate::run::dir::RunDir;

/// The prior of `round` was fitted: its network (ELBO priors) is saved as
/// `checkpoints/prior-r<round>.bpk` and the fit's final loss reported.
pub(super) fn fitted(
    run: &RunDir,
    round: usize,
    losses: &[f32],
    net: Option<&BetaPriorNet>,
    progress: &mut dyn FnMut(Progress<'_>),
) -> crate::io::ReadResult<()> {
    if let Some(n) = net {
        crate::run::dir::save_module(&run.path.join(format!("checkpoints/prior-r{round}.bpk")), n)?;
    }
    if let Some(l) = losses.last() {
        progress(Progress::Line(format!(
            "round {round}: prior fitted ({} steps, final −ELBO {l:.3})",
            losses.len()
        )));
    }
    Ok(())
}

/// The ELBO network as of the last prior fit before round `last` finished (-C: round 0;
/// -I: the last round), or `None` when the method has no ELBO prior.
pub(super) fn resume_net(
    run: &RunDir,
    cfg: &TrainConfig,
    windows: &SegmentWindows,
    last: usize,
) -> Result<Option<BetaPriorNet>, PipelineError> {
    if !(cfg.align.method.uses_prior() && cfg.align.prior == PriorKind::Elbo) {
        return Ok(None);
    }
    let fit = match cfg.align.variant {
        PriorVariant::Once => 0,
        PriorVariant::Incremental => last,
    };
    let p = run.path.join(format!("checkpoints/prior-r{fit}.bpk"));
    Ok(Some(
        crate::align::protocol::prior_net(&cfg.align, windows)
            .try_load_file(&p)
            .map_err(|e| unreadable_checkpoint(&p, e.to_string()))?,
    ))
}
