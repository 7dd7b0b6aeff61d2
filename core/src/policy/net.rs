//! The ε-network of a diffusion policy: the quick MLP, the FiLM MLP, the 1-D U-Net or the
//! obs-as-cond transformer, one module type so training, checkpoints and sampling need no
//! special cases.

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::film_mlp::{EpsFilmMlp, EpsFilmMlpConfig};
use super::layers::init_seeded;
use super::mlp::{EpsMlp, EpsMlpConfig};
use super::transformer::{EpsTransformer, EpsTransformerConfig, SplitTransformer};
use super::unet::{EpsUnet, EpsUnetConfig};

/// Anything that predicts the noise of a noisy action chunk.
pub trait EpsModel {
    /// Shapes: `noisy` `[B, H, A]`, `t` B diffusion steps, `cond` `[B, To, O]` → `[B, H, A]`.
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3>;

    /// This model for inference with each call's work split into `parts` parts on threads,
    /// where the network can split one call (the transformer's decoder, by heads and
    /// columns); its predictions are this model's. `None` (the default) where it cannot. It
    /// may copy weights: build it once for many calls.
    fn split(&self, parts: usize) -> Option<Box<dyn EpsModel + Sync + '_>> {
        let _ = parts;
        None
    }
}

impl EpsModel for EpsMlp {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        self.forward(noisy, t, cond)
    }
}

impl EpsModel for EpsFilmMlp {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        self.forward(noisy, t, cond)
    }
}

impl EpsModel for EpsUnet {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        self.forward(noisy, t, cond)
    }
}

impl EpsModel for EpsTransformer {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        self.forward(noisy, t, cond)
    }

    fn split(&self, parts: usize) -> Option<Box<dyn EpsModel + Sync + '_>> {
        Some(Box::new(EpsTransformer::split(self, parts)))
    }
}

impl EpsModel for SplitTransformer<'_> {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        self.forward(noisy, t, cond)
    }
}

/// Which ε-network a policy uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NetKind {
    /// [`EpsMlp`]: fast, for quick presets; sees the observations once, at its input.
    #[default]
    Mlp,
    /// [`EpsTransformer`]: Chi et al.'s transformer, obs-as-cond.
    Transformer,
    /// [`EpsFilmMlp`]: a residual MLP with LayerNorm, FiLM-conditioned in every block.
    FilmMlp,
    /// [`EpsUnet`]: Chi et al.'s conditional 1-D temporal U-Net (diffusion_policy's
    /// low-dim default).
    Unet,
}

impl NetKind {
    /// The names `net` accepts, as a user writes them.
    pub const NAMES: &'static str = "mlp, film-mlp, unet or transformer";

    /// The name as a config writes it.
    pub fn name(self) -> &'static str {
        match self {
            NetKind::Mlp => "mlp",
            NetKind::Transformer => "transformer",
            NetKind::FilmMlp => "film-mlp",
            NetKind::Unet => "unet",
        }
    }
}

impl std::str::FromStr for NetKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mlp" => Ok(NetKind::Mlp),
            "transformer" => Ok(NetKind::Transformer),
            "film-mlp" => Ok(NetKind::FilmMlp),
            "unet" => Ok(NetKind::Unet),
            _ => Err(format!(
                "unknown network `{s}`: expected {}",
                NetKind::NAMES
            )),
        }
    }
}

/// The ε-network, either kind.
// burn's Module derive needs the modules inline (no Box); there are few instances.
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum EpsNet {
    /// The MLP.
    Mlp(EpsMlp),
    /// The transformer.
    Transformer(EpsTransformer),
    /// The FiLM MLP.
    FilmMlp(EpsFilmMlp),
    /// The U-Net.
    Unet(EpsUnet),
}

impl EpsModel for EpsNet {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        match self {
            EpsNet::Mlp(m) => m.forward(noisy, t, cond),
            EpsNet::Transformer(m) => m.forward(noisy, t, cond),
            EpsNet::FilmMlp(m) => m.forward(noisy, t, cond),
            EpsNet::Unet(m) => m.forward(noisy, t, cond),
        }
    }

    fn split(&self, parts: usize) -> Option<Box<dyn EpsModel + Sync + '_>> {
        match self {
            EpsNet::Mlp(_) | EpsNet::FilmMlp(_) | EpsNet::Unet(_) => None,
            EpsNet::Transformer(m) => EpsModel::split(m, parts),
        }
    }
}

/// Settings of either network.
#[derive(Debug, Clone, PartialEq)]
pub enum EpsNetConfig {
    /// MLP settings.
    Mlp(EpsMlpConfig),
    /// Transformer settings.
    Transformer(EpsTransformerConfig),
    /// FiLM MLP settings.
    FilmMlp(EpsFilmMlpConfig),
    /// U-Net settings.
    Unet(EpsUnetConfig),
}

impl EpsNetConfig {
    /// Builds the network on `device` from the backend's current RNG state.
    pub fn init(&self, device: &Device) -> EpsNet {
        match self {
            EpsNetConfig::Mlp(c) => EpsNet::Mlp(c.init(device)),
            EpsNetConfig::Transformer(c) => EpsNet::Transformer(c.init(device)),
            EpsNetConfig::FilmMlp(c) => EpsNet::FilmMlp(c.init(device)),
            EpsNetConfig::Unet(c) => EpsNet::Unet(c.init(device)),
        }
    }

    /// Builds the network with weights drawn from `seed`, reproducibly.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> EpsNet {
        init_seeded(device, seed, || self.init(device))
    }
}
