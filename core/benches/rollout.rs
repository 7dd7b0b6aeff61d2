//! MuJoCo stepping speed: 1000 environment steps with uniform random actions (resetting
//! when Hopper falls), the same workload `scripts/gym_speed.py` times in gymnasium.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uapa_core::envs::{Env, EnvKind, Locomotion, LocomotionConfig};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("rollout");
    g.sample_size(20);
    for kind in [EnvKind::HalfCheetah, EnvKind::Hopper] {
        let mut env = Locomotion::new(LocomotionConfig::new(kind)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let actions: Vec<Vec<f64>> = (0..1000)
            .map(|_| {
                (0..env.act_dim())
                    .map(|_| rng.random_range(-1.0..=1.0))
                    .collect()
            })
            .collect();
        g.bench_function(format!("{}_1000_steps", kind.d4rl_name()), |b| {
            b.iter(|| {
                env.reset(&mut rng);
                let mut ret = 0.0;
                for a in &actions {
                    let s = env.step(a);
                    ret += s.reward;
                    if s.terminated {
                        env.reset(&mut rng);
                    }
                }
                black_box(ret)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
