//! Pieces the networks share: the sinusoidal diffusion-step embedding and seeded,
//! reproducible initialisation. The ε-networks and the GMM head import them from here, so
//! no network file imports another.

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};

/// Sinusoidal embedding of diffusion steps (as Chi et al.'s `SinusoidalPosEmb`):
/// [sin(t·f_k), cos(t·f_k)] with f_k = exp(−ln(10⁴)·k/(d/2 − 1)), k = 0 … d/2 − 1.
///
/// Shapes: `t` has B entries → `[B, dim]`.
pub fn step_embedding(t: &[usize], dim: usize, device: &Device) -> Tensor<2> {
    let half = dim / 2;
    let scale = (10_000f64).ln() / (half.max(2) - 1) as f64;
    let row = |ti: usize| {
        let f: Vec<f64> = (0..half)
            .map(|k| ti as f64 * (-(k as f64) * scale).exp())
            .collect();
        let mut r: Vec<f32> = f.iter().map(|x| x.sin() as f32).collect();
        r.extend(f.iter().map(|x| x.cos() as f32));
        r
    };
    // A batch holds ~1000 windows but only the schedule's ~100 distinct steps: each step's
    // row is computed once (the same numbers; the libm calls were ~3 % of an alignment step).
    let mut rows: std::collections::HashMap<usize, Vec<f32>> = Default::default();
    let mut v = Vec::with_capacity(t.len() * 2 * half);
    for &ti in t {
        v.extend_from_slice(rows.entry(ti).or_insert_with(|| row(ti)));
    }
    Tensor::from_data(TensorData::new(v, [t.len(), 2 * half]), device)
}

/// burn draws initial weights from a per-backend global RNG (possibly lazily, when a
/// parameter is first read). Seeding, initialising and reading every parameter under one
/// lock keeps concurrent initialisations (parallel tests, several models) reproducible.
static INIT_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Reads every float parameter, forcing burn's lazy initialisation.
struct Touch;

impl burn::module::ModuleVisitor for Touch {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// Runs `init` with the backend RNG of `device` seeded by `seed`, under a process-wide
/// lock, and materialises every parameter before releasing it.
pub fn init_seeded<M: Module>(device: &Device, seed: u64, init: impl FnOnce() -> M) -> M {
    with_seeded_rng(device, seed, || {
        let m = init();
        m.visit(&mut Touch);
        m
    })
}

/// Runs `f` with the backend RNG of `device` seeded by `seed`, holding the process-wide lock
/// that [`init_seeded`] holds: whatever `f` draws from burn's RNG (dropout masks) is then a
/// function of `seed` alone, and no initialisation elsewhere in the process is reseeded
/// under its feet, nor reseeds `f`'s.
pub fn with_seeded_rng<R>(device: &Device, seed: u64, f: impl FnOnce() -> R) -> R {
    let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    device.seed(seed);
    f()
}

/// The diffusion-step encoder of Chi et al.'s U-Net (and of the FiLM MLP): the sinusoidal
/// embedding of width `dim`, then Linear(dim, 4·dim), Mish, Linear(4·dim, dim).
#[derive(Module, Debug)]
pub struct StepEncoder {
    up: burn::nn::Linear,
    down: burn::nn::Linear,
    dim: usize,
}

impl StepEncoder {
    /// A new encoder of width `dim` on `device`.
    pub fn new(dim: usize, device: &Device) -> Self {
        StepEncoder {
            up: burn::nn::LinearConfig::new(dim, 4 * dim).init(device),
            down: burn::nn::LinearConfig::new(4 * dim, dim).init(device),
            dim,
        }
    }

    /// Shapes: `t` B diffusion steps → `[B, dim]`.
    pub fn forward(&self, t: &[usize], device: &Device) -> Tensor<2> {
        let e = step_embedding(t, self.dim, device);
        self.down
            .forward(super::activation::mish(self.up.forward(e)))
    }

    /// Chi et al.'s global condition: this encoder's output for `t` followed by the
    /// flattened observation window.
    ///
    /// Shapes: `t` B steps, `obs` `[B, To, O]` → `[B, dim + To·O]`.
    pub fn global_cond(&self, t: &[usize], obs: Tensor<3>) -> Tensor<2> {
        let [b, to, o] = obs.dims();
        let device = obs.device();
        Tensor::cat(vec![self.forward(t, &device), obs.reshape([b, to * o])], 1)
    }
}

/// Feature-wise linear modulation (Perez et al. 2018) as Chi et al.'s residual blocks do it
/// with `cond_predict_scale`: Mish, then one Linear from the condition to a per-channel
/// scale and bias, applied as `scale · h + bias`.
#[derive(Module, Debug)]
pub struct Film {
    proj: burn::nn::Linear,
    channels: usize,
}

impl Film {
    /// A new modulation of `channels` channels from a `cond_dim`-wide condition.
    pub fn new(cond_dim: usize, channels: usize, device: &Device) -> Self {
        Film {
            proj: burn::nn::LinearConfig::new(cond_dim, 2 * channels).init(device),
            channels,
        }
    }

    /// The scale and bias, each `[B, channels]`.
    ///
    /// Shapes: `cond` `[B, cond_dim]` → (`[B, C]`, `[B, C]`).
    pub fn scale_bias(&self, cond: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let sb = self.proj.forward(super::activation::mish(cond));
        let c = self.channels;
        (sb.clone().narrow(1, 0, c), sb.narrow(1, c, c))
    }
}
