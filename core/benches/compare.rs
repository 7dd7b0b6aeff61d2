//! `make bench-compare`'s runner for uapa's side (`scripts/bench-compare.py` alternates it
//! with `scripts/bench_python.py`): times one workload of `workloads` and prints one JSON
//! line `{"workload", "times": [seconds per repetition], "flops"}`.
//!
//! ```text
//! compare --list
//! compare --prepare DIR            # writes DIR/d4rl-1m.hdf5 and DIR/votes-1m-x4.u8
//! compare WORKLOAD REPS [--data DIR] [--warmup N]
//! ```
//!
//! A plain binary (`harness = false`), built in the bench profile like the criterion benches.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::optim::AdamWConfig;
use burn::tensor::{Tensor, TensorData};
use gemm::Parallelism;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uapa_core::diagnostics::agreement::fleiss_kappa;
use uapa_core::diagnostics::pairs::{pair_stats, ByPair};
use uapa_core::diagnostics::posteriors::segment_posteriors;
use uapa_core::diagnostics::Options;
use uapa_core::envs::{Env, EnvKind, Locomotion, LocomotionConfig};
use uapa_core::policy::config::BcConfig;
use uapa_core::policy::diffusion::{ddpm_grads, normal, sample_ddim_sharded};
use uapa_core::policy::mlp::EpsMlpConfig;
use uapa_core::policy::net::{EpsNetConfig, NetKind};
use uapa_core::policy::shard::sampling_shards;
use uapa_core::policy::transformer::EpsTransformerConfig;
use uapa_core::policy::Schedule;

mod workloads;
use workloads::{flops, A, H, O, TO, WINDOWS};

const WORKLOADS: &[&str] = &[
    "quick_step",
    "medium_step",
    "bc_step",
    "bc_step_unet",
    "bc_step_film",
    "sample_mlp_b1",
    "sample_mlp_b64",
    "sample_tf_b1",
    "sample_tf_b64",
    "sample_unet_b1",
    "sample_unet_b64",
    "sample_film_b1",
    "sample_film_b64",
    "diagnostics_1m",
    "load_1m",
    "rollout_halfcheetah",
    "rollout_hopper",
    "gemm_1024_1t",
    "gemm_1024_2t",
];

fn transformer() -> EpsNetConfig {
    EpsNetConfig::Transformer(
        EpsTransformerConfig::new(A, H, O, TO)
            .with_width(256)
            .with_heads(4)
            .with_layers(4)
            .with_ff(1024),
    )
}

fn mlp() -> EpsNetConfig {
    EpsNetConfig::Mlp(EpsMlpConfig::new(A, H, O, TO))
}

/// The U-Net and FiLM MLP at their `[bc]` defaults (scripts/bench_python.py builds the same
/// from scripts/net_vectors.py's PyTorch modules).
fn field_net(name: &str) -> EpsNetConfig {
    let cfg = BcConfig::new().with_horizon(H).with_obs_steps(TO);
    let cfg = if name.contains("unet") {
        cfg.with_net(NetKind::Unet)
    } else {
        cfg.with_net(NetKind::FilmMlp)
    };
    cfg.net_config(O, A)
}

/// One repetition of a workload, and its FLOPs where counted.
type Job = (Box<dyn FnMut()>, Option<f64>);

fn job(name: &str, data: &Path) -> Result<Job, String> {
    Ok(match name {
        "quick_step" | "medium_step" => {
            let (net, pairs, fwd) = if name == "quick_step" {
                (NetKind::Mlp, 32, flops::mlp_forward())
            } else {
                (NetKind::Transformer, 8, flops::transformer_forward())
            };
            let (mut al, triples) = workloads::aligner(net, pairs);
            let f = flops::step(fwd, 2 * pairs * WINDOWS, true);
            (
                Box::new(move || {
                    black_box(al.train_step(&triples).expect("finite"));
                }),
                Some(f),
            )
        }
        "bc_step" | "bc_step_unet" | "bc_step_film" => {
            let device = uapa_core::policy::backend::train_device();
            let (net, f) = if name == "bc_step" {
                (
                    transformer(),
                    Some(flops::step(flops::transformer_forward(), 256, false)),
                )
            } else {
                (field_net(name), None)
            };
            let mut model = net.init_seeded(&device, 1);
            let mut opt = AdamWConfig::new().init();
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            let b = 256;
            let shards = workloads::shards(BcConfig::new().shards);
            let x0 = normal(&mut rng, [b, H, A], &device).clamp(-1.0, 1.0);
            let cond = normal(&mut rng, [b, TO, O], &device);
            let s = Schedule::squared_cosine(100);
            (
                Box::new(move || {
                    let (_, grads) = ddpm_grads(
                        &model,
                        &s,
                        x0.clone(),
                        cond.clone(),
                        &mut rng,
                        shards,
                        uapa_core::policy::config::Prediction::Epsilon,
                    );
                    model = opt.step(1e-4, model.clone(), grads);
                }),
                f,
            )
        }
        n if n.starts_with("sample_") => {
            let (cfg, fwd) = if n.contains("_mlp_") {
                (mlp(), Some(flops::mlp_forward()))
            } else if n.contains("_tf_") {
                (transformer(), Some(flops::transformer_forward()))
            } else {
                (field_net(n), None)
            };
            let batch: usize = n
                .rsplit("_b")
                .next()
                .and_then(|b| b.parse().ok())
                .ok_or("batch")?;
            let plain = uapa_core::policy::backend::device();
            let shards = workloads::shards(sampling_shards());
            let net = cfg.init_seeded(&plain, 1);
            let s = Schedule::squared_cosine(100);
            let cond = Tensor::from_data(
                TensorData::new(vec![0.1f32; batch * TO * O], [batch, TO, O]),
                &plain,
            );
            (
                Box::new(move || {
                    let x = sample_ddim_sharded(&net, &s, cond.clone(), (H, A), 10, 3, shards);
                    black_box(x.into_data());
                }),
                fwd.map(|f| 10.0 * batch as f64 * f),
            )
        }
        "diagnostics_1m" => {
            let (set, _) = workloads::vote_set(1_000_000, 4);
            let v = Options::default()
                .validate(&set)
                .map_err(|e| e.to_string())?;
            (
                Box::new(move || {
                    let by = ByPair::new(&set);
                    let seg = segment_posteriors(&set, &v);
                    let pairs = pair_stats(&set, &v, &by);
                    let k = fleiss_kappa(pairs.iter().map(|p| [p.first, p.second, p.tie]));
                    black_box((seg.len(), pairs.len(), k));
                }),
                None,
            )
        }
        "load_1m" => {
            let path = data.join("d4rl-1m.hdf5");
            workloads::ensure_d4rl_file(&path);
            (
                Box::new(move || {
                    let s = uapa_core::io::d4rl::read(&path, &Default::default()).expect("read");
                    black_box(s.len());
                }),
                None,
            )
        }
        "rollout_halfcheetah" | "rollout_hopper" => {
            let kind = if name.ends_with("halfcheetah") {
                EnvKind::HalfCheetah
            } else {
                EnvKind::Hopper
            };
            let mut env =
                Locomotion::new(LocomotionConfig::new(kind)).map_err(|e| e.to_string())?;
            let mut rng = workloads::rollout_rng();
            let actions = workloads::random_actions(env.act_dim(), &mut rng);
            (
                Box::new(move || {
                    black_box(workloads::rollout_1000(&mut env, &actions, &mut rng));
                }),
                None,
            )
        }
        "gemm_1024_1t" | "gemm_1024_2t" => {
            let n = 1024;
            let par = if name.ends_with("1t") {
                Parallelism::None
            } else {
                Parallelism::Rayon(2)
            };
            let (a, b) = workloads::gemm_operands(n);
            let mut c = vec![0.0f32; n * n];
            (
                Box::new(move || workloads::matmul(n, &a, &b, &mut c, par)),
                Some(2.0 * (n * n * n) as f64),
            )
        }
        other => return Err(format!("unknown workload {other:?}; --list shows them")),
    })
}

fn prepare(dir: &Path) {
    workloads::ensure_d4rl_file(&dir.join("d4rl-1m.hdf5"));
    let votes = dir.join("votes-1m-x4.u8");
    if !votes.exists() {
        let (_, codes) = workloads::vote_set(1_000_000, 4);
        let tmp = votes.with_extension("tmp");
        std::fs::write(&tmp, codes).expect("write votes");
        std::fs::rename(&tmp, &votes).expect("rename votes");
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    // As the `uapa` binary does; not for loading, which a user does once per process: with
    // freed buffers kept, every repetition after the first would reuse already-faulted
    // memory that neither a fresh process nor h5py gets.
    if args.first().map(String::as_str) != Some("load_1m") {
        uapa_core::policy::backend::keep_freed_memory();
    }
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let data = PathBuf::from(flag("--data").unwrap_or_else(|| "target/bench-data".into()));
    match args.first().map(String::as_str) {
        None | Some("--list") => {
            for w in WORKLOADS {
                println!("{w}");
            }
        }
        Some("--prepare") => prepare(Path::new(args.get(1).map_or("target/bench-data", |s| s))),
        Some(name) => {
            let reps: usize = args.get(1).and_then(|r| r.parse().ok()).unwrap_or(10);
            let warmup: usize = flag("--warmup").and_then(|w| w.parse().ok()).unwrap_or(2);
            let (mut run, flops) = job(name, &data).unwrap_or_else(|e| {
                eprintln!("compare: {e}");
                std::process::exit(2)
            });
            for _ in 0..warmup {
                run();
            }
            let times: Vec<f64> = (0..reps)
                .map(|_| {
                    let t = Instant::now();
                    run();
                    t.elapsed().as_secs_f64()
                })
                .collect();
            println!(
                "{}",
                serde_json::json!({"workload": name, "times": times, "flops": flops})
            );
        }
    }
}
