//! The shared BC reference of an experiment's cells.
//!
//! Regression (found while starting the Lift study): the shared BC reference was trained in
//! one go, so a kill lost all of its steps. It now keeps a complete checkpoint every
//! `CHECKPOINT_EVERY` steps and resumes from it: a reference interrupted after its first
//! checkpoint ends with exactly the weights of an uninterrupted one.
//!
//! Its evaluation is cached beside it (every cell of a seed used to roll the same reference
//! out again): a run that reads the cache reports what a fresh evaluation gives.

mod common;

use uapa_core::align::train::Reference;
use uapa_core::envs::datasets::DatasetKind;
use uapa_core::run::pipeline::{prepare, reference, train, Progress, TrainConfig};

/// The reference's ε-predictions on a fixed input: equal weights give equal bits.
fn outputs(r: &Reference) -> Vec<f32> {
    use burn::tensor::{Device, Tensor, TensorData};
    use uapa_core::policy::net::EpsModel;
    let Reference::Diffusion(p) = r else {
        unreachable!("a diffusion reference")
    };
    let device = Device::flex();
    let (h, a, o) = (p.config.horizon, p.act_dim, p.obs_dim);
    let x: Vec<f32> = (0..4 * h * a)
        .map(|i| ((i * 37) % 11) as f32 / 5.0 - 1.0)
        .collect();
    let c: Vec<f32> = (0..4 * 2 * o)
        .map(|i| ((i * 13) % 7) as f32 / 3.0 - 1.0)
        .collect();
    let x = Tensor::<3>::from_data(TensorData::new(x, [4, h, a]), &device);
    let c = Tensor::<3>::from_data(TensorData::new(c, [4, 2, o]), &device);
    p.model
        .predict(x, &[3, 30, 60, 90], c)
        .into_data()
        .try_to_vec()
        .unwrap()
}

#[test]
fn an_interrupted_reference_resumes_to_the_same_weights() {
    let store = common::hopper(DatasetKind::Medium, 2000, 42);
    let cfg: TrainConfig = toml::from_str(
        "[data]\nenv = \"hopper\"\n[bc]\nsteps = 1300\nwarmup = 10\nhidden = 16\nlayers = 2\nbatch = 32\n",
    )
    .unwrap();
    let whole = tempfile::tempdir().unwrap();
    let a = reference(&cfg, &store, "sha", false, 7, whole.path(), &mut |_| {}).unwrap();

    // A "kill" at step 1200: after the checkpoint at 1000, before the end.
    let cut = tempfile::tempdir().unwrap();
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        reference(&cfg, &store, "sha", false, 7, cut.path(), &mut |p| {
            if let Progress::Tick { done: 1200, .. } = p {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    let mut lines = Vec::new();
    let b = reference(&cfg, &store, "sha", false, 7, cut.path(), &mut |p| {
        if let Progress::Line(l) = p {
            lines.push(l);
        }
    })
    .unwrap();
    assert!(
        lines.iter().any(|l| l.contains("at step 1000")),
        "no resume line: {lines:?}"
    );
    assert_eq!(outputs(&a), outputs(&b));
    // And the checkpoint folders are gone once the reference is saved.
    let left: Vec<_> = walk(cut.path())
        .into_iter()
        .filter(|p| p.contains("partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

fn walk(dir: &std::path::Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        out.push(p.display().to_string());
        if p.is_dir() {
            out.extend(walk(&p));
        }
    }
    out
}

/// The `Progress::Line`s a call reports.
fn lines_of<T>(f: impl FnOnce(&mut dyn FnMut(Progress<'_>)) -> T) -> (T, Vec<String>) {
    let mut lines = Vec::new();
    let out = f(&mut |p| {
        if let Progress::Line(l) = p {
            lines.push(l);
        }
    });
    (out, lines)
}

#[test]
fn a_cached_reference_evaluation_reports_what_a_fresh_one_does() {
    let base = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../presets/quick.toml"),
    )
    .unwrap();
    let cfg: TrainConfig = toml::from_str(&base).unwrap();
    let work = tempfile::tempdir().unwrap();
    let evaluating = |lines: &[String]| {
        lines
            .iter()
            .filter(|l| l.starts_with("evaluating the reference"))
            .count()
    };
    // The shared stage evaluates the reference once ...
    let (r, lines) = lines_of(|p| prepare(&cfg, work.path(), p));
    r.unwrap();
    assert_eq!(evaluating(&lines), 1, "{lines:?}");
    let cache: Vec<_> = walk(work.path())
        .into_iter()
        .filter(|p| p.contains("refeval-hopper-2-"))
        .collect();
    assert_eq!(cache.len(), 1, "{cache:?}");
    // ... and a cell reads it.
    let out = tempfile::tempdir().unwrap();
    let (cached, lines) = lines_of(|p| train(&cfg, &out.path().join("a"), work.path(), p));
    let cached = cached.unwrap();
    assert_eq!(evaluating(&lines), 0, "{lines:?}");
    // Without the cache the same run evaluates afresh and reports the same numbers.
    std::fs::remove_file(&cache[0]).unwrap();
    let (fresh, lines) = lines_of(|p| train(&cfg, &out.path().join("b"), work.path(), p));
    let fresh = fresh.unwrap();
    assert_eq!(evaluating(&lines), 1, "{lines:?}");
    assert!(cached.reference_return.is_some());
    assert_eq!(cached, fresh);
    // A different episode count is another evaluation, not the cached one.
    let mut more = cfg.clone();
    more.eval.episodes = 3;
    let (r, lines) = lines_of(|p| prepare(&more, work.path(), p));
    r.unwrap();
    assert_eq!(evaluating(&lines), 1, "{lines:?}");
}

/// Rollouts of the reference report progress while they run (they printed nothing for the
/// 20 minutes 40 Transport rollouts take): the rollouts phase gets ticks, the first right
/// after the batch's resets.
#[test]
fn rollouts_of_the_reference_tick_while_they_run() {
    let base = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../presets/quick.toml"),
    )
    .unwrap();
    let mut cfg: TrainConfig = toml::from_str(&base).unwrap();
    cfg.data.rollouts = 3;
    let work = tempfile::tempdir().unwrap();
    let mut phase = String::new();
    let mut ticks = Vec::new();
    prepare(&cfg, work.path(), &mut |p| match p {
        Progress::Phase { name, .. } => phase = name.to_string(),
        Progress::Tick { done, msg } if phase == "rollouts" => ticks.push((done, msg)),
        _ => {}
    })
    .unwrap();
    assert_eq!(ticks.first(), Some(&(0, "step 1".to_string())), "{ticks:?}");
    assert!(ticks.iter().all(|(done, _)| *done < 3), "{ticks:?}");
}
