//! The ε-network of a diffusion policy: the quick MLP or the obs-as-cond transformer, one
//! module type so training, checkpoints and sampling need no special cases.

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::layers::init_seeded;
use super::mlp::{EpsMlp, EpsMlpConfig};
use super::transformer::{EpsTransformer, EpsTransformerConfig, SplitTransformer};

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
#[serde(rename_all = "lowercase")]
pub enum NetKind {
    /// [`EpsMlp`]: fast, for quick presets.
    #[default]
    Mlp,
    /// [`EpsTransformer`]: Chi et al.'s transformer, obs-as-cond.
    Transformer,
}

impl std::str::FromStr for NetKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mlp" => Ok(NetKind::Mlp),
            "transformer" => Ok(NetKind::Transformer),
            _ => Err(format!(
                "unknown network `{s}`: expected mlp or transformer"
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
}

impl EpsModel for EpsNet {
    fn predict(&self, noisy: Tensor<3>, t: &[usize], cond: Tensor<3>) -> Tensor<3> {
        match self {
            EpsNet::Mlp(m) => m.forward(noisy, t, cond),
            EpsNet::Transformer(m) => m.forward(noisy, t, cond),
        }
    }

    fn split(&self, parts: usize) -> Option<Box<dyn EpsModel + Sync + '_>> {
        match self {
            EpsNet::Mlp(_) => None,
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
}

impl EpsNetConfig {
    /// Builds the network on `device` from the backend's current RNG state.
    pub fn init(&self, device: &Device) -> EpsNet {
        match self {
            EpsNetConfig::Mlp(c) => EpsNet::Mlp(c.init(device)),
            EpsNetConfig::Transformer(c) => EpsNet::Transformer(c.init(device)),
        }
    }

    /// Builds the network with weights drawn from `seed`, reproducibly.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> EpsNet {
        init_seeded(device, seed, || self.init(device))
    }
}
