//! Data parallelism inside one training step or one sampling call (issue 22): a batch split
//! into contiguous shards, each run on its own thread, results gathered in shard order.
//!
//! burn's CPU backend parallelises only large matrix products; the element-wise work, the
//! reductions and the autodiff bookkeeping of a step run on the calling thread. Giving each
//! shard its own thread (and, for training, its own autodiff graph: [`fresh`]) keeps every
//! core busy. The shard count is a setting of the run, never the machine's core count, and
//! the summation order is fixed (shard 0 first), so a result depends on the count alone.
//!
//! Used by BC ([`super::bc`]), DDIM sampling ([`super::diffusion`]) and the alignment step
//! (`align/shard.rs`). Imports only burn and [`super::backend`].

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::tensor::Tensor;

/// Contiguous ranges of items `0..n` for `shards` shards (at most `n`, at least 1), sizes
/// differing by at most one, the larger first.
pub fn shard_ranges(n: usize, shards: usize) -> Vec<std::ops::Range<usize>> {
    let shards = shards.clamp(1, n.max(1));
    let (q, r) = (n / shards, n % shards);
    let mut lo = 0;
    (0..shards)
        .map(|s| {
            let len = q + usize::from(s < r);
            let range = lo..lo + len;
            lo += len;
            range
        })
        .collect()
}

/// `job` over `items` as tasks of rayon's global pool (the one burn-flex's matrix products
/// use, so a shard's own parallel products share its workers rather than oversubscribing the
/// cores); the results in item order. A panic in a shard is re-raised here.
pub fn on_threads<T: Send, R: Send>(items: Vec<T>, job: impl Fn(T) -> R + Sync) -> Vec<R> {
    use rayon::prelude::*;
    items.into_par_iter().with_max_len(1).map(&job).collect()
}

/// `job` run on a thread of rayon's global pool, the caller waiting for it. Work that splits
/// itself many times over (a split transformer call joins its parts some 30 times per
/// forward) should start inside the pool: a join there runs one part on the current worker
/// and lets another worker steal the rest, where a join from outside the pool hands every
/// part to the workers and wakes the caller afterwards (measured on a first version of the
/// split forward, 2 cores: 6.1 ms per forward started inside the pool, 7.1 ms outside).
pub fn in_pool<R: Send>(job: impl FnOnce() -> R + Send) -> R {
    let mut out = None;
    rayon::scope(|_| out = Some(job()));
    out.expect("the scope ran its body")
}

/// Shards for sampling on the chosen backend: the machine's available parallelism on the
/// CPU backend (`flex`), where DDIM treats every row on its own and sharded chunks are
/// bit-for-bit the unsharded ones (tested), so the count cannot change a result; 1 on the
/// other backends, which parallelise a batch themselves. `UAPA_SAMPLING_SHARDS=N` (N ≥ 1)
/// overrides it, e.g. `1` to time the unsharded sampler or to leave cores to other work; a
/// value that is not a count ≥ 1 is ignored, as for `UAPA_EVAL_WORKERS`.
pub fn sampling_shards() -> usize {
    if let Some(n) = shard_override(std::env::var("UAPA_SAMPLING_SHARDS").ok().as_deref()) {
        return n;
    }
    match super::backend::Backend::from_env() {
        Ok(super::backend::Backend::Flex) | Err(_) => {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        }
        Ok(_) => 1,
    }
}

/// The shard count an override variable's value asks for: a count ≥ 1, else none.
fn shard_override(value: Option<&str>) -> Option<usize> {
    value
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&n| n >= 1)
}

/// A copy of an autodiff module with fresh autodiff leaves (same parameter ids and values):
/// a forward on it builds a graph of its own. Shards of one step must not share leaves, or
/// burn merges their graphs into one, locked by one mutex (and consumed by the first
/// backward).
pub fn fresh<M: Module>(module: &M) -> M {
    module.valid().train()
}

/// The shards' gradients on `module`'s parameters, summed in shard order.
pub fn sum_grads<M: Module>(module: &M, grads: Vec<GradientsParams>) -> GradientsParams {
    let mut acc = GradientsAccumulator::<M>::new();
    for g in grads {
        acc.accumulate(module, g);
    }
    acc.grads()
}

struct Flatten<'a> {
    grads: &'a GradientsParams,
    out: Vec<f32>,
}

impl ModuleVisitor for Flatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.out.extend(g.into_data().iter::<f32>());
        }
    }
}

/// Every gradient of `grads` on `module`'s float parameters, in the module's visiting order,
/// flattened (to compare two gradients of one module element by element).
pub fn flat_grads<M: Module>(module: &M, grads: &GradientsParams) -> Vec<f32> {
    let mut v = Flatten {
        grads,
        out: Vec::new(),
    };
    module.visit(&mut v);
    v.out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_ranges_cover_the_items_in_order() {
        assert_eq!(shard_ranges(7, 3), vec![0..3, 3..5, 5..7]);
        assert_eq!(shard_ranges(2, 4), vec![0..1, 1..2]);
        assert_eq!(shard_ranges(5, 1), vec![0..5]);
        assert_eq!(shard_ranges(0, 3), vec![0..0]);
    }

    #[test]
    fn the_sampling_override_takes_counts_and_ignores_the_rest() {
        assert_eq!(shard_override(Some("1")), Some(1));
        assert_eq!(shard_override(Some(" 3 ")), Some(3));
        assert_eq!(shard_override(Some("0")), None);
        assert_eq!(shard_override(Some("two")), None);
        assert_eq!(shard_override(Some("-1")), None);
        assert_eq!(shard_override(None), None);
    }

    #[test]
    fn results_come_back_in_item_order() {
        let out = on_threads((0..5).collect(), |i: usize| i * 10);
        assert_eq!(out, vec![0, 10, 20, 30, 40]);
        assert!(on_threads(Vec::<usize>::new(), |i| i).is_empty());
    }
}
