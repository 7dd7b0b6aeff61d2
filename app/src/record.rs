//! `--rerun` / `--rerun-spawn`: opens the recording before any work starts.

use anyhow::Result;

use crate::cli::RecordArgs;

/// The recorder of a command, or `None` without `--rerun` / `--rerun-spawn`.
#[cfg(feature = "rerun")]
pub type Recorder = uapa_core::report::record::Recorder;

/// Stand-in when the binary is built without the `rerun` feature: never constructed.
#[cfg(not(feature = "rerun"))]
pub enum Recorder {}

// The uninhabited stand-in has the methods the commands call, so they need no `cfg`.
#[cfg(not(feature = "rerun"))]
#[allow(missing_docs)]
impl Recorder {
    pub fn progress(&self, _: &uapa_core::run::pipeline::Progress<'_>) {
        match *self {}
    }
    pub fn bc_step(&self, _: usize, _: f64, _: f64) {
        match *self {}
    }
    pub fn frame(&self, _: &str, _: &uapa_core::envs::Frame<'_>) {
        match *self {}
    }
    pub fn pairs(
        &self,
        _: &uapa_core::PreferenceSet,
        _: &uapa_core::TrajectoryStore,
        _: Option<&str>,
    ) {
        match *self {}
    }
    pub fn posteriors(&self, _: &uapa_core::PreferenceSet) {
        match *self {}
    }
}

/// Opens the recording `a` asks for; an unwritable file or an unreachable viewer is an error
/// now, before training starts.
#[cfg(feature = "rerun")]
pub fn open(a: &RecordArgs, application: &'static str) -> Result<Option<Recorder>> {
    use uapa_core::report::record::{RecordOptions, Target};
    let target = match (&a.rerun, a.rerun_spawn) {
        (Some(p), _) => Target::File(p.clone()),
        (None, true) => Target::Spawn,
        (None, false) => return Ok(None),
    };
    let opts = RecordOptions {
        episodes: a.rerun_episodes,
        pairs: a.rerun_pairs,
    };
    Ok(Some(Recorder::open(&target, application, opts)?))
}

/// Without the `rerun` feature the flags are an error.
#[cfg(not(feature = "rerun"))]
pub fn open(a: &RecordArgs, _application: &'static str) -> Result<Option<Recorder>> {
    if a.rerun.is_some() || a.rerun_spawn {
        anyhow::bail!(
            "this uapa was built without rerun recordings; rebuild with `--features rerun`"
        );
    }
    Ok(None)
}

/// Says where the recording went (after the work, so the line is not lost under a bar).
pub fn done(a: &RecordArgs, rec: Option<Recorder>) {
    let Some(rec) = rec else { return };
    #[cfg(feature = "rerun")]
    {
        rec.finish();
        if rec.dropped() > 0 {
            eprintln!("rerun: {} log calls failed and were dropped", rec.dropped());
        }
        drop(rec);
        if let Some(p) = &a.rerun {
            crate::outln!(
                "rerun recording in {}; open it with `rerun {}`",
                p.display(),
                p.display()
            );
        }
    }
    #[cfg(not(feature = "rerun"))]
    {
        let _ = a;
        match rec {}
    }
}
