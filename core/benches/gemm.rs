//! The float32 matrix-multiply peak of this machine, the yardstick for what fraction of it a
//! training step reaches: square products C = A·B (n = 256, 512, 1024) through the `gemm`
//! crate burn's CPU backend calls, on one thread and on two (rayon). GFLOP/s = 2n³ / median
//! time (`scripts/bench-report.py` computes it).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gemm::Parallelism;

mod workloads;
use workloads::matmul;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("gemm_f32");
    g.sample_size(20);
    for n in [256usize, 512, 1024] {
        let (a, b) = workloads::gemm_operands(n);
        let mut out = vec![0.0f32; n * n];
        for (threads, par) in [(1, Parallelism::None), (2, Parallelism::Rayon(2))] {
            // One level of names (`gemm_f32/n512_2t`): the report reads group/name.
            g.bench_function(format!("n{n}_{threads}t"), |bch| {
                bch.iter(|| matmul(n, black_box(&a), black_box(&b), &mut out, par))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
