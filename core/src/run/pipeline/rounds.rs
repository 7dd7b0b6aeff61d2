//! Stage 5, the alignment rounds (Algorithm 1's loop, run by [`crate::align::protocol`]),
//! written as a run directory: per-step metrics, per-round files and checkpoints, and the
//! resumption of a run after its last finished round.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::data::dataset;
use super::eval::{self, TrainResult};
use super::events::{unreadable_checkpoint, PipelineError, Progress};
use super::labels::{preferences, preferences_of, store_rows};
use super::prior;
use super::reference::{reference, reference_key, reference_rollouts};
use super::settings::{env_of, TrainConfig};
use crate::align::protocol::{run_protocol_from, Event, Resume, RoundEval, RoundResult};
use crate::align::quality::{round_quality, RoundInputs};
use crate::align::train::Reference;
use crate::data::prefs::PreferenceSet;
use crate::io::{sha256_file, write_atomic};
use crate::policy::bc::DiffusionPolicy;
use crate::policy::gmm::GmmPolicy;
use crate::policy::segments::SegmentWindows;
use crate::run::dir::{Metric, RunDir, Status};

/// Held-out dataset windows the drift instrument evaluates every round.
const DRIFT_WINDOWS: usize = 256;

/// [`train`](super::train), stopping after `stop_after` more rounds when given (for time-sliced jobs);
/// `None` is returned when rounds remain.
pub fn train_rounds(
    cfg: &TrainConfig,
    out: &Path,
    work: &Path,
    stop_after: Option<usize>,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Option<TrainResult>, PipelineError> {
    let env = env_of(cfg)?;
    if cfg.data.rollouts > 0 && !cfg.data.labels.is_empty() {
        return Err(PipelineError::Config(
            "data.rollouts labels new rollouts with scripted annotators; it cannot be combined with data.labels (label files index the dataset)".into(),
        ));
    }
    let (store, data_path) = dataset(cfg, work, progress)?;
    // Labels of the data itself are checked before the (slow) reference is trained.
    let own_labels = if cfg.data.rollouts == 0 {
        let (set, paths) = preferences(cfg, &store, work)?;
        set.check_range(store_rows(&set, &store), &data_path)?;
        Some((set, paths))
    } else {
        None
    };
    let data_sha = sha256_file(&data_path).map_err(|e| crate::io::ReadError::io(&data_path, e))?;
    let method = cfg.align.method;
    let seed = cfg.align.seed;
    let reference = reference(
        cfg,
        &store,
        &data_sha,
        method.gaussian(),
        seed,
        work,
        progress,
    )?;
    // Drift is measured on dataset windows no labelled segment covers (all of them when the
    // labels are on rollouts), the same sample, steps and noise every round.
    let covered = own_labels
        .as_ref()
        .map(|(set, _)| crate::align::drift::covered_rows(set, &store));
    let drift_sample =
        crate::align::drift::held_out(&store, &reference, covered.as_deref(), DRIFT_WINDOWS, seed);
    let drift_reference = reference.clone();
    // What identifies the reference (its cached rollouts and evaluation are keyed by it).
    let ref_key = reference_key(cfg, &data_sha, method.gaussian(), seed);
    // The trajectories that are labelled and aligned on: the data, or (the paper's protocol
    // for manipulation) rollouts of the reference trained on it.
    let (store, data_path, data_sha, set, label_paths) = match own_labels {
        Some((set, paths)) => (store, data_path, data_sha, set, paths),
        None => {
            let (ro, ro_path, ro_sha) =
                reference_rollouts(cfg, env, &reference, &ref_key, work, progress)?;
            let (set, paths) = preferences_of(cfg, &ro, Some(&ro_sha), work)?;
            set.check_range(store_rows(&set, &ro), &ro_path)?;
            (ro, ro_path, ro_sha, set, paths)
        }
    };
    let bcc = reference.bc_config().clone();
    let (on, an) = match &reference {
        Reference::Diffusion(p) => (p.obs_norm.clone(), p.act_norm.clone()),
        Reference::Gmm(p) => (p.obs_norm.clone(), p.act_norm.clone()),
    };
    let windows = SegmentWindows::build(
        &set,
        &store,
        &on,
        &an,
        bcc.horizon,
        bcc.obs_steps,
        cfg.align.stride,
    )
    .map_err(|s| {
        PipelineError::Config(format!(
            "segment {s} of the labels lies outside {}: labels and dataset do not match",
            data_path.display()
        ))
    })?;
    let old_config = std::fs::read_to_string(out.join("config.toml")).ok();
    let run = RunDir::create(out)?;
    write_config(&run, cfg, &data_path, &data_sha, &label_paths)?;
    let same = old_config.is_some_and(|o| {
        std::fs::read_to_string(out.join("config.toml")).is_ok_and(|n| same_settings(&o, &n))
    });
    let resume = if same {
        resume_state(&run, cfg, &reference, &windows)?
    } else {
        None
    };
    let first = resume.as_ref().map_or(0, |r| r.done.len());
    if first > 0 {
        progress(Progress::Line(format!(
            "resuming {} after round {}",
            out.display(),
            first - 1
        )));
    }
    let rounds = cfg.rounds.min(set.rounds().len());
    if rounds == 0 {
        return Err(PipelineError::Config("the labels have no rounds".into()));
    }
    let total = rounds * cfg.align.steps;
    let status = |phase: &str, step: usize, finished: bool| Status {
        phase: phase.into(),
        step,
        of: total,
        finished,
    };
    run.write_status(&status("prior", first * cfg.align.steps, false))?;
    run.truncate_metrics(first * cfg.align.steps)?;
    let limit = stop_after.map_or(rounds, |n| (first + n).min(rounds));
    let reference_eval = eval::reference(cfg, env, &reference, &ref_key, work, progress)?;
    progress(Progress::Phase {
        name: method.name(),
        of: total,
    });
    let t0 = std::time::Instant::now();
    // Ground truth for the round instruments, when the labelled data has rewards.
    let returns = crate::diagnostics::posteriors::segment_returns(&set, &store)
        .ok()
        .flatten();
    let set_rounds = set.rounds();
    let mut io_err: Option<crate::io::ReadError> = None;
    let mut on_event = |e: Event<'_>| {
        let res: crate::io::ReadResult<()> = (|| {
            match e {
                Event::Prior { round, losses, net } => {
                    prior::fitted(&run, round, losses, net, progress)?
                }
                Event::Step {
                    round,
                    step,
                    terms,
                    lr,
                } => {
                    let g = round * cfg.align.steps + step;
                    progress(Progress::Tick {
                        done: g + 1,
                        msg: format!("round {round} loss {:.4}", terms.total),
                    });
                    progress(Progress::Step {
                        round,
                        step: g,
                        terms,
                        lr,
                    });
                    if step % 5 == 0 || step + 1 == cfg.align.steps {
                        let mut t = std::collections::BTreeMap::new();
                        t.insert("mle".into(), terms.mle);
                        t.insert("prior".into(), terms.prior);
                        t.insert("bc".into(), terms.bc);
                        t.insert("abar".into(), terms.abar);
                        t.insert("mean_abs_advantage".into(), terms.mean_abs_advantage);
                        t.insert("saturated".into(), terms.saturated);
                        // Measured on every `GRAD_NORMS_EVERY`-th step (a metrics row then).
                        if let Some(g) = terms.grad_norms {
                            t.insert("grad_norm_mle".into(), g.mle);
                            t.insert("grad_norm_prior".into(), g.prior);
                            t.insert("grad_norm_bc".into(), g.bc);
                            t.insert("grad_ratio_prior_mle".into(), g.prior_over_mle());
                            t.insert("grad_ratio_bc_mle".into(), g.bc_over_mle());
                        }
                        run.append_metric(&Metric {
                            step: g,
                            round,
                            loss: terms.total,
                            lr,
                            steps_per_s: (g + 1) as f64 / t0.elapsed().as_secs_f64(),
                            terms: t,
                        })?;
                        run.write_status(&status("align", g + 1, false))?;
                    }
                }
                Event::Round {
                    result: r,
                    theta,
                    ema,
                } => {
                    write_round(&run, &set, r)?;
                    let mut q = round_quality(&RoundInputs {
                        set: &set,
                        round: set_rounds[r.round],
                        next: set_rounds.get(r.round + 1).copied(),
                        returns: returns.as_deref(),
                        priors: &r.priors,
                        advantages: &r.advantages,
                        abar_running: r.abar_running,
                        ties: cfg.align.ties,
                    });
                    let (lp, lr) = crate::align::drift::bc_losses(
                        ema.unwrap_or(theta),
                        &drift_reference,
                        &drift_sample,
                        seed,
                    );
                    (q.bc_loss_policy, q.bc_loss_reference) = (Some(lp), Some(lr));
                    q.bc_loss_held_out = Some(drift_sample.held_out);
                    let p = run.path.join(format!("rounds/r{}/quality.json", r.round));
                    write_atomic(&p, &serde_json::to_vec_pretty(&q).expect("serialisable"))
                        .map_err(|e| crate::io::ReadError::io(&p, e))?;
                    let save = |name: &str, policy: &Reference| {
                        let ck = run
                            .path
                            .join(format!("checkpoints/{name}-r{}.bpk", r.round));
                        match policy {
                            Reference::Diffusion(p) => crate::run::dir::save_module(&ck, &p.model),
                            Reference::Gmm(p) => crate::run::dir::save_module(&ck, &p.model),
                        }
                    };
                    save("theta", theta)?;
                    if let Some(e) = ema {
                        save("theta-ema", e)?;
                    }
                    // Written last: its presence marks the round as finished.
                    let p = run.path.join(format!("rounds/r{}/result.json", r.round));
                    write_atomic(&p, &serde_json::to_vec(r).expect("serialisable"))
                        .map_err(|e| crate::io::ReadError::io(&p, e))?;
                    if let Some(line) = eval::round_line(r) {
                        progress(Progress::Line(line));
                    }
                    progress(Progress::Round {
                        result: r,
                        step: (r.round + 1) * cfg.align.steps,
                    });
                }
                Event::Frame { round, frame } => progress(Progress::Frame {
                    round: Some(round),
                    frame,
                }),
            }
            Ok(())
        })();
        if let Err(e) = res {
            io_err.get_or_insert(e);
        }
    };
    // The last round is the run's (`rounds`), not this slice's `limit`.
    let eval = (cfg.eval.episodes > 0).then_some(RoundEval {
        last: Some((rounds - 1, cfg.eval.final_count())),
        ..RoundEval::every(env, cfg.eval.episodes, cfg.eval.seed)
    });
    let results = run_protocol_from(
        reference,
        &set,
        windows,
        &cfg.align,
        limit,
        eval,
        resume,
        &mut on_event,
    )?;
    if let Some(e) = io_err {
        return Err(e.into());
    }
    if results.len() < rounds {
        run.write_status(&status("align", results.len() * cfg.align.steps, false))?;
        return Ok(None);
    }
    let res = eval::result(cfg, env, &results, reference_eval.as_ref());
    let p = run.path.join("results.json");
    write_atomic(&p, &serde_json::to_vec_pretty(&res).expect("serialisable"))
        .map_err(|e| crate::io::ReadError::io(&p, e))?;
    run.write_status(&status("done", total, true))?;
    Ok(Some(res))
}

/// The finished rounds of an existing run directory and the checkpoints after the last one.
fn resume_state(
    run: &RunDir,
    cfg: &TrainConfig,
    reference: &Reference,
    windows: &SegmentWindows,
) -> Result<Option<Resume>, PipelineError> {
    use burn::module::Module;
    let mut done: Vec<RoundResult> = Vec::new();
    while let Ok(b) = std::fs::read(run.path.join(format!("rounds/r{}/result.json", done.len()))) {
        match serde_json::from_slice(&b) {
            Ok(r) => done.push(r),
            Err(_) => break,
        }
    }
    let Some(last) = done.len().checked_sub(1) else {
        return Ok(None);
    };
    fn load<M: Module>(m: &M, ck: &Path) -> Result<M, PipelineError> {
        m.clone()
            .try_load_file(ck)
            .map_err(|e| unreadable_checkpoint(ck, e.to_string()).into())
    }
    let load = |name: &str| {
        let ck = run.path.join(format!("checkpoints/{name}-r{last}.bpk"));
        Ok::<_, PipelineError>(match reference {
            Reference::Diffusion(p) => Reference::Diffusion(DiffusionPolicy {
                model: load(&p.model, &ck)?,
                ..p.clone()
            }),
            Reference::Gmm(p) => Reference::Gmm(GmmPolicy {
                model: load(&p.model, &ck)?,
                ..p.clone()
            }),
        })
    };
    let theta = load("theta")?;
    let ema = if cfg.align.ema {
        Some(load("theta-ema")?)
    } else {
        None
    };
    let prior_net = prior::resume_net(run, cfg, windows, last)?;
    Ok(Some(Resume {
        done,
        theta,
        ema,
        prior_net,
    }))
}

/// Whether two `config.toml` texts describe the same run: the same `[run]` inputs and the
/// same settings once missing keys take their defaults, so a run written before a setting
/// existed (at its default) still resumes.
///
/// A run written before `align.shards` / `bc.shards` existed ran every step on one shard, so
/// its missing keys read as 1, not as today's default: it resumes only under a config that
/// asks for one shard, since another count would continue it with other rounding.
fn same_settings(old: &str, new: &str) -> bool {
    let parse = |t: &str, stored: bool| -> Option<(Option<toml::Value>, TrainConfig)> {
        let mut table: toml::Table = toml::from_str(t).ok()?;
        if stored {
            for section in ["align", "bc"] {
                if let Some(toml::Value::Table(s)) = table.get_mut(section) {
                    s.entry("shards").or_insert(toml::Value::Integer(1));
                } else {
                    let mut s = toml::Table::new();
                    s.insert("shards".into(), toml::Value::Integer(1));
                    table.insert(section.into(), toml::Value::Table(s));
                }
            }
        }
        let run = table.remove("run");
        let cfg: TrainConfig = toml::Value::Table(table).try_into().ok()?;
        Some((run, cfg))
    };
    match (parse(old, true), parse(new, false)) {
        (Some(a), Some(b)) => a == b,
        _ => old == new,
    }
}

fn write_config(
    run: &RunDir,
    cfg: &TrainConfig,
    dataset: &Path,
    sha: &str,
    labels: &[PathBuf],
) -> crate::io::ReadResult<()> {
    #[derive(Serialize)]
    struct RunInfo<'a> {
        version: u32,
        dataset: &'a Path,
        dataset_sha256: &'a str,
        labels: Vec<(String, String)>,
    }
    #[derive(Serialize)]
    struct File<'a> {
        run: RunInfo<'a>,
        #[serde(flatten)]
        cfg: &'a TrainConfig,
    }
    let labels = labels
        .iter()
        .map(|p| {
            (
                p.display().to_string(),
                sha256_file(p).unwrap_or_else(|_| "(folder)".into()),
            )
        })
        .collect();
    let p = run.path.join("config.toml");
    let text = toml::to_string_pretty(&File {
        run: RunInfo {
            version: crate::run::dir::RUN_VERSION,
            dataset,
            dataset_sha256: sha,
            labels,
        },
        cfg,
    })
    .map_err(|e| crate::io::ReadError::Value {
        path: p.clone(),
        key: "/".into(),
        detail: e.to_string(),
        hint: "this is a bug in uapa".into(),
    })?;
    write_atomic(&p, text.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))
}

fn write_round(run: &RunDir, set: &PreferenceSet, r: &RoundResult) -> crate::io::ReadResult<()> {
    let dir = run.path.join(format!("rounds/r{}", r.round));
    std::fs::create_dir_all(&dir).map_err(|e| crate::io::ReadError::io(&dir, e))?;
    let mut seg = String::from("segment,start,len,alpha,beta,advantage\n");
    for (i, s) in set.segments.iter().enumerate() {
        let (a, b) = r.priors.get(i).copied().unwrap_or((f64::NAN, f64::NAN));
        seg.push_str(&format!(
            "{i},{},{},{a},{b},{}\n",
            s.start, s.len, r.advantages[i]
        ));
    }
    let p = dir.join("segments.csv");
    write_atomic(&p, seg.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    let mut pairs = String::from("pair,first,second,y,margin,contradicts\n");
    for m in &r.margins {
        let pr = set.pairs[m.pair as usize];
        pairs.push_str(&format!(
            "{},{},{},{},{},{}\n",
            m.pair, pr.a, pr.b, m.y, m.margin, m.contradicts
        ));
    }
    let p = dir.join("pairs.csv");
    write_atomic(&p, pairs.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    if let Some(e) = &r.eval {
        let p = dir.join("eval.json");
        write_atomic(&p, &serde_json::to_vec_pretty(e).expect("serialisable"))
            .map_err(|e| crate::io::ReadError::io(&p, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::same_settings;

    /// Regression: runs written before a setting existed resumed from scratch, because the
    /// new key changed the text of `config.toml`; missing keys now compare as defaults.
    #[test]
    fn a_config_without_newer_keys_at_their_defaults_is_the_same_run() {
        let base = "[run]\nversion = 1\ndataset = \"d.hdf5\"\n\n[data]\nenv = \"hopper\"\n";
        let old = format!("{base}[align]\nsteps = 30\n");
        let new = format!(
            "{base}[align]\nsteps = 30\nema = false\nloser_weight = 1.0\nshards = 1\n\n[bc]\nshards = 1\n"
        );
        assert!(same_settings(&old, &new));
        // It ran on one shard: today's default of two would continue it with other rounding.
        let two = format!("{base}[align]\nsteps = 30\n");
        assert!(!same_settings(&old, &two));
        let written = format!("{base}[align]\nsteps = 30\nshards = 2\n\n[bc]\nshards = 2\n");
        assert!(same_settings(&written, &two));
        let ema = format!("{base}[align]\nsteps = 30\nema = true\n");
        assert!(!same_settings(&old, &ema));
        let other_data = old.replace("d.hdf5", "e.hdf5");
        assert!(!same_settings(&old, &other_data));
    }
}
