//! rerun recordings of training, votes and rollouts (cargo feature `rerun`).
//!
//! A [`Recorder`] writes a `.rrd` file ([`Target::File`]) or streams to a viewer
//! ([`Target::Spawn`]: starts `rerun` from `PATH` when none listens, then connects). The
//! recording's layout is public (viewers' blueprints and scripts address these paths):
//!
//! | entity path | archetype | timelines |
//! |---|---|---|
//! | `train/loss/{total,mle,prior,bc}`, `train/abar`, `train/mean_abs_advantage`, `train/lr` | Scalars | `step` |
//! | `train/round` (the round a step belongs to: a staircase marks round boundaries) | Scalars | `step` |
//! | `train/events` (round finished, evaluation return) | TextLog | `step`, `round` |
//! | `rounds/{beta_mean,beta_variance,regret_margin}` (histograms, bin centres as abscissa) | BarChart | `step`, `round` |
//! | `rounds/{contradicting,return}` | Scalars | `step`, `round` |
//! | `rollouts/<who>/ep<k>/bodies` (body frames, labelled) and `…/skeleton` (parent–child links) | Points3D, LineStrips3D | `frame` |
//! | `rollouts/<who>/ep<k>/joints/<joint>`, `…/reward`, `…/return` | Scalars | `frame` |
//! | `bc/loss`, `bc/lr` | Scalars | `step` |
//! | `pairs/p<id>/{a,b}/reward`, `pairs/p<id>/{a,b}/obs/<d>` (named by robomimic key or documented name: static SeriesLines) | Scalars | `t` (step in the segment) |
//! | `pairs/p<id>/votes` (per group and round: first / tie / second) | TextLog | `t` = 0 |
//! | `posteriors/{beta_mean,beta_variance}` (votes of rounds ≤ r) | BarChart | `round` |
//!
//! `<who>` is `reference` (before alignment), `r<k>` (after round k), `bc` or `eval`. In an
//! experiment every path above is prefixed by `cells/<cell name>/`.
//!
//! Recording never fails a run once it started: rerun batches and writes on its own thread,
//! and a logging error is dropped (counted in [`Recorder::dropped`]). The file is checked
//! before any work starts ([`Recorder::open`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use rerun::{
    BarChart, LineStrips3D, Points3D, RecordingStream, Scalars, SeriesLines, TextLog,
    ViewCoordinates,
};

use crate::align::protocol::RoundResult;
use crate::align::train::Terms;
use crate::data::prefs::PreferenceSet;
use crate::data::store::TrajectoryStore;
use crate::diagnostics::beta::BetaPosterior;
use crate::diagnostics::options::Options;
use crate::envs::{Frame, Skeleton};
use crate::run::pipeline::Progress;

/// The rerun version this crate is built with; the viewer must match it
/// (`pip install rerun-sdk==<this>`).
pub const RERUN_VERSION: &str = "0.36.3";

/// Histogram bins of the per-round distributions.
const BINS: usize = 20;

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// A `.rrd` file (parents are created).
    File(PathBuf),
    /// A viewer: the one listening on rerun's default port, or a new `rerun` from `PATH`.
    Spawn,
}

/// Settings of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordOptions {
    /// Episodes recorded of every evaluation (the first ones; 0 records none).
    pub episodes: usize,
    /// Pairs recorded by [`Recorder::pairs`] (the first ones).
    pub pairs: usize,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            episodes: 2,
            pairs: 50,
        }
    }
}

/// Why a recording could not start.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file cannot be written.
    #[error("cannot write the rerun recording {path}: {reason}; give --rerun a writable path")]
    Unwritable {
        /// The file.
        path: PathBuf,
        /// What the system said.
        reason: String,
    },
    /// No viewer could be started or reached.
    #[error("cannot reach a rerun viewer: {0}; install it with `pip install rerun-sdk=={RERUN_VERSION}` (puts `rerun` on PATH) or record to a file with --rerun <file.rrd>")]
    Viewer(String),
}

/// One recorded episode: its skeleton, entity paths (built once, not per frame) and the
/// return so far.
struct Track {
    parents: Vec<usize>,
    labels: Vec<String>,
    bodies: String,
    links: String,
    joints: Vec<String>,
    reward: String,
    ret_path: String,
    ret: f64,
}

impl Track {
    fn new(path: &str, sk: Skeleton) -> Self {
        Track {
            parents: sk.parents,
            labels: sk.bodies.into_iter().skip(1).collect(),
            bodies: format!("{path}/bodies"),
            links: format!("{path}/skeleton"),
            joints: sk
                .joints
                .iter()
                .map(|j| format!("{path}/joints/{j}"))
                .collect(),
            reward: format!("{path}/reward"),
            ret_path: format!("{path}/return"),
            ret: 0.0,
        }
    }
}

/// A rerun recording being written.
pub struct Recorder {
    rec: RecordingStream,
    opts: RecordOptions,
    /// Per recorded episode (`rollouts/<who>/ep<k>`).
    tracks: Mutex<HashMap<String, Track>>,
    dropped: AtomicUsize,
}

impl Recorder {
    /// Starts a recording named `application` (e.g. `uapa train`). For a file, the file is
    /// created now, so an unwritable path is an error before any work starts.
    pub fn open(
        target: &Target,
        application: &'static str,
        opts: RecordOptions,
    ) -> Result<Self, RecordError> {
        let builder = rerun::RecordingStreamBuilder::new(application);
        let rec = match target {
            Target::File(path) => {
                let unwritable = |reason: String| RecordError::Unwritable {
                    path: path.clone(),
                    reason,
                };
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|e| unwritable(e.to_string()))?;
                }
                // rerun opens the file on its writer thread; opening it here first turns a
                // bad path into an error now instead of a log line later.
                std::fs::File::create(path).map_err(|e| unwritable(e.to_string()))?;
                builder.save(path).map_err(|e| unwritable(e.to_string()))?
            }
            Target::Spawn => builder
                .spawn()
                .map_err(|e| RecordError::Viewer(e.to_string()))?,
        };
        Ok(Recorder {
            rec,
            opts,
            tracks: Mutex::new(HashMap::new()),
            dropped: AtomicUsize::new(0),
        })
    }

    /// Log calls that failed (serialisation; never expected) and were dropped.
    pub fn dropped(&self) -> usize {
        self.dropped.load(Ordering::Relaxed)
    }

    fn log<A: rerun::AsComponents + ?Sized>(&self, path: &str, what: &A) {
        if self.rec.log(path, what).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn log_static<A: rerun::AsComponents + ?Sized>(&self, path: &str, what: &A) {
        if self.rec.log_static(path, what).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn scalar(&self, path: &str, x: f64) {
        if x.is_finite() {
            self.log(path, &Scalars::single(x));
        }
    }

    /// Records one event of the training pipeline (`uapa train` / `uapa experiment`);
    /// other events are ignored.
    pub fn progress(&self, p: &Progress<'_>) {
        self.progress_in("", p);
    }

    fn progress_in(&self, prefix: &str, p: &Progress<'_>) {
        match p {
            Progress::Step {
                round,
                step,
                terms,
                lr,
            } => self.step(prefix, *round, *step, terms, *lr),
            Progress::Round { result, step } => self.round(prefix, result, *step),
            Progress::Frame { round, frame } => {
                let who = round.map_or("reference".to_string(), |r| format!("r{r}"));
                self.frame(&format!("{prefix}rollouts/{who}"), frame);
            }
            Progress::Cell { name, event } => {
                self.progress_in(&format!("{prefix}cells/{name}/"), event)
            }
            _ => {}
        }
    }

    /// The loss terms of one alignment step; `step` counts over all rounds.
    pub fn step(&self, prefix: &str, round: usize, step: usize, t: &Terms, lr: f64) {
        self.rec.set_time_sequence("step", step as i64);
        for (name, x) in [
            ("loss/total", t.total),
            ("loss/mle", t.mle),
            ("loss/prior", t.prior),
            ("loss/bc", t.bc),
            ("abar", t.abar),
            ("mean_abs_advantage", t.mean_abs_advantage),
            ("lr", lr),
            ("round", round as f64),
        ] {
            self.scalar(&format!("{prefix}train/{name}"), x);
        }
    }

    /// A finished round: distributions of the prior's Beta means and variances and of the
    /// regret margins, the share of contradicted pairs and the evaluation return.
    pub fn round(&self, prefix: &str, r: &RoundResult, step: usize) {
        self.rec.set_time_sequence("step", step as i64);
        self.rec.set_time_sequence("round", r.round as i64);
        let posts: Vec<BetaPosterior> = r
            .priors
            .iter()
            .filter_map(|&(a, b)| BetaPosterior::new(a, b))
            .collect();
        if !posts.is_empty() {
            let means: Vec<f64> = posts.iter().map(BetaPosterior::mean).collect();
            let vars: Vec<f64> = posts.iter().map(BetaPosterior::variance).collect();
            self.histogram(&format!("{prefix}rounds/beta_mean"), &means, 0.0, 1.0);
            // A Beta variance is at most 1/4 (mass at both ends); 1/12 is Beta(1, 1).
            let top = vars.iter().copied().fold(0.0, f64::max).max(1e-12);
            self.histogram(&format!("{prefix}rounds/beta_variance"), &vars, 0.0, top);
        }
        let margins: Vec<f64> = r.margins.iter().map(|m| m.margin).collect();
        if !margins.is_empty() {
            let m = margins
                .iter()
                .fold(0.0f64, |s, x| s.max(x.abs()))
                .max(1e-12);
            self.histogram(&format!("{prefix}rounds/regret_margin"), &margins, -m, m);
            let bad = r.margins.iter().filter(|m| m.contradicts).count();
            self.scalar(
                &format!("{prefix}rounds/contradicting"),
                bad as f64 / margins.len() as f64,
            );
        }
        let mut text = format!("round {} finished ({} pairs)", r.round, r.pairs);
        if let Some(e) = &r.eval {
            self.scalar(&format!("{prefix}rounds/return"), e.mean);
            text.push_str(&format!(": return {:.1} ± {:.1}", e.mean, e.std));
        }
        self.log(&format!("{prefix}train/events"), &TextLog::new(text));
        self.rec.reset_time();
    }

    /// Counts of `x` in [`BINS`] equal bins over `[lo, hi]` (values outside go to the end
    /// bins), logged as a bar chart over the bin centres.
    fn histogram(&self, path: &str, x: &[f64], lo: f64, hi: f64) {
        let (counts, centres) = histogram(x, lo, hi, BINS);
        self.log(path, &BarChart::new(counts).with_abscissa(centres));
    }

    /// One BC step (`uapa bc`).
    pub fn bc_step(&self, step: usize, loss: f64, lr: f64) {
        self.rec.set_time_sequence("step", step as i64);
        self.scalar("bc/loss", loss);
        self.scalar("bc/lr", lr);
    }

    /// One state of an evaluation rollout under `base` (e.g. `rollouts/eval`): the body
    /// frames as labelled points with the parent–child links, joint positions, the reward
    /// and the return so far. Episodes past [`RecordOptions::episodes`] are skipped.
    pub fn frame(&self, base: &str, f: &Frame<'_>) {
        if f.episode >= self.opts.episodes {
            return;
        }
        let Some(pose) = f.env.pose() else { return };
        let path = format!("{base}/ep{}", f.episode);
        let mut tracks = self.tracks.lock().unwrap_or_else(|e| e.into_inner());
        if !tracks.contains_key(&path) {
            let Some(sk) = f.env.skeleton() else { return };
            // MuJoCo is z-up.
            self.log_static(&path, &ViewCoordinates::RIGHT_HAND_Z_UP());
            tracks.insert(path.clone(), Track::new(&path, sk));
        }
        let tr = tracks.get_mut(&path).expect("inserted above");
        self.rec.set_time_sequence("frame", f.t as i64);
        let p = |i: usize| pose.bodies[i].map(|x| x as f32);
        // Body 0 is MuJoCo's world frame: neither drawn nor linked to.
        let links: Vec<Vec<[f32; 3]>> = (1..pose.bodies.len())
            .filter(|&i| tr.parents.get(i).is_some_and(|&q| q != 0 && q != i))
            .map(|i| vec![p(tr.parents[i]), p(i)])
            .collect();
        self.log(
            &tr.bodies,
            &Points3D::new((1..pose.bodies.len()).map(p))
                .with_radii([0.04])
                .with_labels(tr.labels.iter().cloned()),
        );
        self.log(&tr.links, &LineStrips3D::new(links).with_radii([0.02]));
        for (joint, q) in tr.joints.iter().zip(&pose.joints) {
            self.scalar(joint, *q);
        }
        if f.t == 0 {
            tr.ret = 0.0;
        } else {
            tr.ret += f.reward;
            self.scalar(&tr.reward, f.reward);
        }
        self.scalar(&tr.ret_path, tr.ret);
    }

    /// The first [`RecordOptions::pairs`] pairs of a preference set as time series of both
    /// segments (reward and every observation dimension over the step in the segment) with
    /// their votes as a text entry; segments outside `store` are skipped. Each observation
    /// series is named by its robomimic key or the locomotion task's documented name
    /// (`file`: the dataset's file name, for the task when the store's metadata lacks it);
    /// the entity paths keep the index, so tools that address them are unaffected.
    pub fn pairs(&self, set: &PreferenceSet, store: &TrajectoryStore, file: Option<&str>) {
        use crate::diagnostics::posteriors::{index_rows, segment_rows};
        let index = index_rows(set, store);
        let names: Vec<Option<String>> = (0..store.obs_dim())
            .map(|d| {
                store.obs_name(d).or_else(|| {
                    crate::envs::EnvKind::documented_obs_name(store, d, file).map(String::from)
                })
            })
            .collect();
        for (p, pair) in set.pairs.iter().enumerate().take(self.opts.pairs) {
            let seg =
                |s: u32| segment_rows(index.as_deref(), store.len(), set.segments[s as usize]);
            let (Some(ra), Some(rb)) = (seg(pair.a), seg(pair.b)) else {
                continue;
            };
            let base = format!("pairs/p{p}");
            for (side, rows) in [("a", &ra), ("b", &rb)] {
                for (d, name) in names.iter().enumerate() {
                    if let Some(name) = name {
                        let lines = SeriesLines::new().with_names([name.as_str()]);
                        self.log_static(&format!("{base}/{side}/obs/{d}"), &lines);
                    }
                }
                for (t, &row) in rows.iter().enumerate() {
                    self.rec.set_time_sequence("t", t as i64);
                    if let Some(r) = &store.rewards {
                        self.scalar(&format!("{base}/{side}/reward"), f64::from(r[row]));
                    }
                    for (d, &x) in store.observations.row(row).iter().enumerate() {
                        self.scalar(&format!("{base}/{side}/obs/{d}"), f64::from(x));
                    }
                }
            }
            self.rec.set_time_sequence("t", 0);
            self.log(&format!("{base}/votes"), &TextLog::new(votes_text(set, p)));
        }
        self.rec.reset_time();
    }

    /// Distributions of the segments' Beta posterior means and variances from the votes of
    /// rounds ≤ r, for every round r of the set (default counting [`Options`]).
    pub fn posteriors(&self, set: &PreferenceSet) {
        use crate::diagnostics::posteriors::segment_posteriors;
        let rounds = set.rounds();
        for &r in &rounds {
            let mut opts = Options::default();
            for &later in rounds.iter().filter(|&&x| x > r) {
                opts.round_weights.insert(later, 0.0);
            }
            let Ok(v) = opts.validate(set) else { continue };
            let posts = segment_posteriors(set, &v);
            let means: Vec<f64> = posts.iter().map(|s| s.posterior.mean()).collect();
            let vars: Vec<f64> = posts.iter().map(|s| s.posterior.variance()).collect();
            self.rec.set_time_sequence("round", i64::from(r));
            self.histogram("posteriors/beta_mean", &means, 0.0, 1.0);
            let top = vars.iter().copied().fold(0.0, f64::max).max(1e-12);
            self.histogram("posteriors/beta_variance", &vars, 0.0, top);
        }
        self.rec.reset_time();
    }

    /// Waits until everything logged so far is written (or sent to the viewer).
    pub fn finish(&self) {
        // A failed flush only loses the tail of a recording; the run's own files are intact.
        let _ = self.rec.flush_blocking();
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.finish();
    }
}

/// `votes` as one line per (group, round): `g0 r1: 3 first · 1 tie · 0 second`.
fn votes_text(set: &PreferenceSet, pair: usize) -> String {
    let mut lines: Vec<String> = set
        .votes
        .iter()
        .filter(|v| v.pair as usize == pair)
        .map(|v| {
            let g = set
                .groups
                .get(v.group as usize)
                .map_or("?", |g| g.name.as_str());
            format!(
                "{g} r{}: {} first · {} tie · {} second",
                v.round, v.first, v.tie, v.second
            )
        })
        .collect();
    lines.sort();
    if lines.is_empty() {
        "no votes".into()
    } else {
        lines.join("\n")
    }
}

/// Counts of `x` in `bins` equal bins over `[lo, hi]` (outside values clamp to the end bins;
/// non-finite ones are left out) and the bin centres.
pub fn histogram(x: &[f64], lo: f64, hi: f64, bins: usize) -> (Vec<f64>, Vec<f64>) {
    let bins = bins.max(1);
    let w = (hi - lo) / bins as f64;
    let mut counts = vec![0.0; bins];
    for &v in x.iter().filter(|v| v.is_finite()) {
        let k = if w > 0.0 {
            (((v - lo) / w).floor().max(0.0) as usize).min(bins - 1)
        } else {
            0
        };
        counts[k] += 1.0;
    }
    let centres = (0..bins).map(|k| lo + (k as f64 + 0.5) * w).collect();
    (counts, centres)
}

/// Whether `path` names a recording file (`.rrd`).
pub fn is_rrd(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "rrd")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_bins_by_hand() {
        // Bins of width 0.25 over [0, 1]: 0.1 → 0; 0.25 → 1 (left-closed); 0.5 → 2;
        // 1.0 and 7 clamp into the last bin; −1 clamps into the first; NaN is left out.
        let (c, m) = histogram(&[0.1, 0.25, 0.5, 1.0, 7.0, -1.0, f64::NAN], 0.0, 1.0, 4);
        assert_eq!(c, vec![2.0, 1.0, 1.0, 2.0]);
        assert_eq!(m, vec![0.125, 0.375, 0.625, 0.875]);
    }

    #[test]
    fn unwritable_file_is_an_error_before_work() {
        let dir = tempfile::tempdir().unwrap();
        let blocker = dir.path().join("file");
        std::fs::write(&blocker, b"x").unwrap();
        // A folder under a plain file cannot exist.
        let bad = blocker.join("sub/run.rrd");
        let err = Recorder::open(&Target::File(bad.clone()), "t", RecordOptions::default())
            .err()
            .expect("error");
        let msg = err.to_string();
        assert!(msg.contains(&bad.display().to_string()), "{msg}");
        assert!(msg.contains("writable path"), "{msg}");
    }
}
