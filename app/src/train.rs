//! `uapa bc` and `uapa eval`.

use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, bail, Result};
use indicatif::{ProgressBar, ProgressStyle};
use uapa_core::envs::EnvKind;
use uapa_core::io::inspect::{self, Loaded};
use uapa_core::policy::bc::Trainer;
use uapa_core::policy::config::{lr_at, BcConfig};
use uapa_core::policy::eval::evaluate_observed;
use uapa_core::run::dir::{Metric, RunDir, Status};

use crate::cli::{BcArgs, RecordArgs};

fn env_kind(s: &str) -> Result<EnvKind> {
    EnvKind::parse(s).ok_or_else(|| anyhow!("unknown environment {s:?}: use {}", EnvKind::NAMES))
}

/// `uapa bc`.
pub fn bc(a: BcArgs) -> Result<()> {
    let env = env_kind(&a.env)?;
    let Loaded::Store { store, .. } = inspect::load(&a.dataset)? else {
        bail!("{} holds labels, not a dataset", a.dataset.display());
    };
    if store.is_empty() {
        bail!("{} has no transitions", a.dataset.display());
    }
    let cfg = bc_config(&a)?;
    uapa_core::policy::backend::Backend::from_env()?.device()?;
    let rec = crate::record::open(&a.record, "uapa bc")?;
    let run = RunDir::create(&a.out)?;
    // As before the readers stopped hashing: empty when the dataset is not one file.
    let sha = uapa_core::io::sha256_file(&a.dataset).unwrap_or_default();
    run.write_config(&cfg, &a.dataset, &sha)?;
    run.write_status(&Status {
        phase: "train".into(),
        step: 0,
        of: cfg.steps,
        finished: false,
    })?;
    let stem = run.path.join("checkpoints/last");
    let mut trainer = if a.resume && stem.with_extension("json").exists() {
        let t = Trainer::resume(&store, &stem)?;
        if t.config != cfg {
            bail!("--resume needs the settings the run started with (its config.toml); got different ones");
        }
        crate::outln!("resuming at step {} of {}", t.step, cfg.steps);
        t
    } else {
        Trainer::new(&store, &cfg)
    };
    run.truncate_metrics(trainer.step)?;
    let bar = ProgressBar::new(cfg.steps as u64);
    bar.set_style(
        ProgressStyle::with_template("bc [{bar:30}] {pos}/{len} {msg} ({per_sec}, eta {eta})")
            .expect("template")
            .progress_chars("=> "),
    );
    bar.set_position(trainer.step as u64);
    let t0 = Instant::now();
    let first = trainer.step;
    let stop = a
        .stop_after
        .map_or(cfg.steps, |n| (first + n).min(cfg.steps));
    while trainer.step < stop {
        let step = trainer.step;
        let loss = trainer.step();
        bar.set_position(step as u64 + 1);
        if let Some(r) = &rec {
            r.bc_step(step, loss as f64, lr_at(&cfg, step));
        }
        if !loss.is_finite() {
            bail!("training diverged: loss is {loss} at step {step}; lower --lr (the last checkpoint is in {})", stem.display());
        }
        if step % 10 == 0 || step + 1 == cfg.steps {
            bar.set_message(format!("loss {loss:.4}"));
            run.append_metric(&Metric {
                step,
                round: 0,
                loss: loss as f64,
                lr: lr_at(&cfg, step),
                steps_per_s: (step + 1 - first) as f64 / t0.elapsed().as_secs_f64(),
                terms: Default::default(),
            })?;
            run.write_status(&Status {
                phase: "train".into(),
                step: step + 1,
                of: cfg.steps,
                finished: false,
            })?;
        }
        if trainer.step % a.checkpoint_every.max(1) == 0 || trainer.step == stop {
            trainer.save(&stem)?;
        }
    }
    bar.finish_and_clear();
    if trainer.step < cfg.steps {
        crate::outln!(
            "stopped at step {} of {}; continue with --resume",
            trainer.step,
            cfg.steps
        );
        return Ok(());
    }
    let policy = trainer.finish();
    run.save_policy(&policy)?;
    crate::outln!(
        "trained {} steps in {:.1} s; run in {}",
        cfg.steps,
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    if a.eval_episodes > 0 {
        run.write_status(&Status {
            phase: "eval".into(),
            step: cfg.steps,
            of: cfg.steps,
            finished: false,
        })?;
        eval_run(
            &run,
            env,
            a.eval_episodes,
            cfg.seed,
            rec.as_ref().map(|r| (r, "rollouts/bc")),
        )?;
    }
    run.write_status(&Status {
        phase: "done".into(),
        step: cfg.steps,
        of: cfg.steps,
        finished: true,
    })?;
    crate::record::done(&a.record, rec);
    Ok(())
}

/// The settings of `uapa bc`: the --config file (or the quick preset), then the flags.
fn bc_config(a: &BcArgs) -> Result<BcConfig> {
    let mut cfg = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| anyhow!("cannot read {}: {e}", p.display()))?;
            uapa_core::run::config::from_toml::<BcConfig>(&text)
                .map_err(|e| anyhow!("{}: not a BC config: {e}", p.display()))?
        }
        None => BcConfig::new(),
    };
    if let Some(n) = &a.net {
        cfg.net = n.parse().map_err(|e: String| anyhow!("--net: {e}"))?;
    }
    if let Some(s) = a.steps {
        cfg.steps = s;
        if a.config.is_none() {
            cfg.warmup = 100.min(s / 10);
        }
    }
    cfg.batch = a.batch.unwrap_or(cfg.batch);
    cfg.lr = a.lr.unwrap_or(cfg.lr);
    cfg.seed = a.seed.unwrap_or(cfg.seed);
    if cfg.steps == 0 || cfg.batch == 0 || cfg.horizon < cfg.obs_steps + cfg.act_steps - 1 {
        bail!(
            "invalid BC settings: need steps > 0, batch > 0 and horizon ≥ obs_steps + act_steps − 1 \
             (got steps {}, batch {}, horizon {}, obs_steps {}, act_steps {})",
            cfg.steps, cfg.batch, cfg.horizon, cfg.obs_steps, cfg.act_steps
        );
    }
    Ok(cfg)
}

/// Evaluates the run's policy, recording the rollouts under `rec`'s path when given.
fn eval_run(
    run: &RunDir,
    env: EnvKind,
    episodes: usize,
    seed: u64,
    rec: Option<(&crate::record::Recorder, &str)>,
) -> Result<()> {
    let policy = run.load_policy()?;
    let e = evaluate_observed(&policy, env, episodes, seed, &mut |f| {
        if let Some((r, base)) = rec {
            r.frame(base, &f);
        }
    })?;
    let p = run.path.join("eval.json");
    uapa_core::io::write_atomic(&p, &serde_json::to_vec_pretty(&e)?)?;
    match e.success {
        Some(sr) => crate::outln!(
            "{} episodes: success {:.0} % ({} of {}); return {:.1} ± {:.1}{}",
            episodes,
            100.0 * sr,
            e.tasks_done.iter().filter(|&&d| Some(d) >= e.tasks).count(),
            episodes,
            e.mean,
            e.std,
            kitchen_levels(&e)
        ),
        None => crate::outln!(
            "{} episodes: return {:.1} ± {:.1} (D4RL normalised {:.1})",
            episodes,
            e.mean,
            e.std,
            e.normalised
        ),
    }
    Ok(())
}

/// `; p1 0.80; p2 …` for tasks with several sub-tasks (Franka Kitchen's p1–p4).
fn kitchen_levels(e: &uapa_core::policy::eval::Evaluation) -> String {
    match e.tasks {
        Some(n) if n > 1 => (1..=n)
            .map(|k| format!("; p{k} {:.0} %", 100.0 * e.at_least(k).unwrap_or(0.0)))
            .collect(),
        _ => String::new(),
    }
}

/// `uapa eval`.
pub fn eval(run: &Path, env: &str, episodes: usize, seed: u64, record: &RecordArgs) -> Result<()> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (run, env) = (RunDir::open(run)?, env_kind(env)?);
    let rec = crate::record::open(record, "uapa eval")?;
    eval_run(
        &run,
        env,
        episodes,
        seed,
        rec.as_ref().map(|r| (r, "rollouts/eval")),
    )?;
    crate::record::done(record, rec);
    Ok(())
}
