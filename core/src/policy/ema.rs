//! Exponential moving average of weights, for evaluation (Chi et al.'s `EMAModel`).
//!
//! decay(step) = clamp(1 − (1 + step)^(−0.75), 0, 0.9999) (inverse gamma 1, power ¾), and
//! after each optimiser step ema ← decay·ema + (1 − decay)·θ, parameter by parameter in the
//! module's visiting order (both modules have the same structure).

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Tensor, TensorData};

/// EMA decay at optimiser step `step` (0-based).
pub fn ema_decay(step: usize) -> f64 {
    (1.0 - (1.0 + step as f64).powf(-0.75)).clamp(0.0, 0.9999)
}

struct Collect(Vec<TensorData>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.push(param.val().into_data());
    }
}

struct Blend {
    live: std::vec::IntoIter<TensorData>,
    decay: f32,
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let live = self.live.next().expect("modules of the same structure");
        let decay = self.decay;
        param.map(|old| {
            let device = old.device();
            let new: Tensor<D> = Tensor::from_data(live, &device);
            old * decay + new * (1.0 - decay)
        })
    }
}

/// Moves `ema` towards `live` with the decay of `step`; returns the updated average.
/// `live` may sit on an autodiff device: only its values are read.
pub fn ema_update<M: Module>(ema: M, live: &M, step: usize) -> M {
    let mut c = Collect(Vec::new());
    live.visit(&mut c);
    let mut b = Blend {
        live: c.0.into_iter(),
        decay: ema_decay(step) as f32,
    };
    ema.map(&mut b)
}
