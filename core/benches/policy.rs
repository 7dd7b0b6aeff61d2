//! Diffusion policy speed: one BC training step (forward + backward + AdamW) with the quick
//! MLP ε-net at HalfCheetah's sizes (H = 8 × A = 6, To = 2 × O = 17, batch 256), and one DDIM
//! action-chunk sample (10 steps) at batch 1 and 64.

use std::hint::black_box;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uapa_core::policy::diffusion::{ddpm_loss, normal, sample_ddim};
use uapa_core::policy::mlp::EpsMlpConfig;
use uapa_core::policy::Schedule;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("policy");
    g.sample_size(20);
    let (h, a, to, o, b) = (8, 6, 2, 17, 256);
    let cfg = EpsMlpConfig::new(a, h, o, to);
    let s = Schedule::squared_cosine(100);
    let device = Device::flex().autodiff();
    let mut model = cfg.init_seeded(&device, 1);
    let mut opt = AdamWConfig::new().init();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let x0 = normal(&mut rng, [b, h, a], &device).clamp(-1.0, 1.0);
    let cond = normal(&mut rng, [b, to, o], &device);
    g.bench_function("bc_step_mlp_quick_b256", |bch| {
        bch.iter(|| {
            let loss = ddpm_loss(&model, &s, x0.clone(), cond.clone(), &mut rng);
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = opt.step(1e-4, model.clone(), grads);
        })
    });
    let plain = Device::flex();
    let net = cfg.init_seeded(&plain, 1);
    for batch in [1usize, 64] {
        let cond = Tensor::from_data(
            TensorData::new(vec![0.1f32; batch * to * o], [batch, to, o]),
            &plain,
        );
        g.bench_function(format!("ddim10_sample_b{batch}"), |bch| {
            bch.iter(|| black_box(sample_ddim(&net, &s, cond.clone(), (h, a), 10, 3)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
