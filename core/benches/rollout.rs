//! MuJoCo stepping speed: 1000 environment steps with uniform random actions (resetting
//! when Hopper falls), the same workload `scripts/gym_speed.py` times in gymnasium.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use uapa_core::envs::{Env, EnvKind, Locomotion, LocomotionConfig};

mod workloads;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("rollout");
    g.sample_size(20);
    for kind in [EnvKind::HalfCheetah, EnvKind::Hopper] {
        let mut env = Locomotion::new(LocomotionConfig::new(kind)).unwrap();
        let mut rng = workloads::rollout_rng();
        let actions = workloads::random_actions(env.act_dim(), &mut rng);
        g.bench_function(format!("{}_1000_steps", kind.d4rl_name()), |b| {
            b.iter(|| black_box(workloads::rollout_1000(&mut env, &actions, &mut rng)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
