//! Diffusion policy speed: one BC training step (forward + backward + AdamW) at HalfCheetah's
//! sizes (H = 8 × A = 6, To = 2 × O = 17) with the quick MLP ε-net (batch 256) and the
//! transformer ε-net at the medium (4 layers) and paper (Chi et al.'s 8 layers) sizes,
//! width 256, 4 heads, feed-forward 1024; and one DDIM action-chunk sample (10 steps) at
//! batch 1 and 64 for both networks. Parameter counts go to target/policy-params.json.
//! The backend is `UAPA_BACKEND`'s (flex by default).

use std::hint::black_box;

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uapa_core::policy::diffusion::{ddpm_loss, normal, sample_ddim};
use uapa_core::policy::mlp::EpsMlpConfig;
use uapa_core::policy::net::EpsNetConfig;
use uapa_core::policy::transformer::EpsTransformerConfig;
use uapa_core::policy::Schedule;

const H: usize = 8;
const A: usize = 6;
const TO: usize = 2;
const O: usize = 17;

fn nets() -> Vec<(&'static str, EpsNetConfig, usize)> {
    let tf = |layers| {
        EpsNetConfig::Transformer(
            EpsTransformerConfig::new(A, H, O, TO)
                .with_width(256)
                .with_heads(4)
                .with_layers(layers)
                .with_ff(1024),
        )
    };
    vec![
        (
            "mlp_quick",
            EpsNetConfig::Mlp(EpsMlpConfig::new(A, H, O, TO)),
            256,
        ),
        ("transformer_medium", tf(4), 256),
        ("transformer_paper", tf(8), 256),
    ]
}

fn bench(c: &mut Criterion) {
    // As the `uapa` binary does.
    uapa_core::policy::backend::keep_freed_memory();
    let mut g = c.benchmark_group("policy");
    g.sample_size(10);
    let s = Schedule::squared_cosine(100);
    let mut params = serde_json::Map::new();
    for (name, cfg, b) in nets() {
        let device = uapa_core::policy::backend::train_device();
        let mut model = cfg.init_seeded(&device, 1);
        params.insert(name.into(), model.num_params().into());
        let mut opt = AdamWConfig::new().init();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let x0 = normal(&mut rng, [b, H, A], &device).clamp(-1.0, 1.0);
        let cond = normal(&mut rng, [b, TO, O], &device);
        g.bench_function(format!("bc_step_{name}_b{b}"), |bch| {
            bch.iter(|| {
                let loss = ddpm_loss(
                    &model,
                    &s,
                    x0.clone(),
                    cond.clone(),
                    &mut rng,
                    uapa_core::policy::config::Prediction::Epsilon,
                );
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = opt.step(1e-4, model.clone(), grads);
            })
        });
        if name == "transformer_medium" {
            continue;
        }
        let plain = uapa_core::policy::backend::device();
        let net = cfg.init_seeded(&plain, 1);
        for batch in [1usize, 64] {
            let cond = Tensor::from_data(
                TensorData::new(vec![0.1f32; batch * TO * O], [batch, TO, O]),
                &plain,
            );
            g.bench_function(format!("ddim10_sample_{name}_b{batch}"), |bch| {
                bch.iter(|| black_box(sample_ddim(&net, &s, cond.clone(), (H, A), 10, 3)))
            });
        }
    }
    g.finish();
    // Parameter counts for `make bench`'s report.
    let target = std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"));
    let _ = std::fs::write(
        target.join("policy-params.json"),
        serde_json::to_vec_pretty(&params).expect("json"),
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
