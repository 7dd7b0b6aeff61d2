//! Where tensors live: the compute backend, chosen at run time among those compiled in.
//!
//! burn 0.22 dispatches on a runtime [`Device`] instead of a backend type parameter, so the
//! "one type alias" of a backend choice is this module: every model, trainer and sampler in
//! the crate asks [`device`] for its device. `flex` (pure-Rust CPU) is always compiled and
//! is the default; cargo features add `tch` (LibTorch), `cuda` and `wgpu`. Pick one at run
//! time with the `UAPA_BACKEND` environment variable (`flex`, `tch`, `tch-cuda`, `cuda`,
//! `wgpu`).
//!
//! Measured on the 2-core development machine (see the diffusion-policy issue's note): the
//! CubeCL `cpu` backend cannot be built without network access beyond the package
//! registries (its LLVM bundle is downloaded at build time), so it is not offered.

use burn::tensor::Device;

/// A compute backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// burn's pure-Rust CPU backend (always available).
    Flex,
    /// LibTorch on the CPU (feature `tch`).
    Tch,
    /// LibTorch on CUDA device 0 (feature `tch`).
    TchCuda,
    /// CubeCL CUDA, device 0 (feature `cuda`).
    Cuda,
    /// CubeCL wgpu, the default adapter (feature `wgpu`).
    Wgpu,
}

/// A backend that was asked for but cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("backend `{name}` {why}")]
pub struct BackendError {
    /// The name asked for.
    pub name: String,
    /// Why it cannot be used, and what to do.
    pub why: String,
}

impl std::str::FromStr for Backend {
    type Err = BackendError;
    fn from_str(s: &str) -> Result<Self, BackendError> {
        let b = match s {
            "flex" => Backend::Flex,
            "tch" => Backend::Tch,
            "tch-cuda" => Backend::TchCuda,
            "cuda" => Backend::Cuda,
            "wgpu" => Backend::Wgpu,
            _ => {
                return Err(BackendError {
                    name: s.into(),
                    why: "is unknown: expected flex, tch, tch-cuda, cuda or wgpu".into(),
                })
            }
        };
        Ok(b)
    }
}

impl Backend {
    /// The backend named by `UAPA_BACKEND`, `flex` when unset.
    pub fn from_env() -> Result<Self, BackendError> {
        match std::env::var("UAPA_BACKEND") {
            Ok(s) if !s.is_empty() => s.parse(),
            _ => Ok(Backend::Flex),
        }
    }

    /// The plain (inference) device of this backend, or why it is not compiled in.
    pub fn device(self) -> Result<Device, BackendError> {
        let missing = |feature: &str| BackendError {
            name: format!("{self:?}").to_lowercase(),
            why: format!("is not compiled in: rebuild with `--features {feature}`"),
        };
        match self {
            Backend::Flex => Ok(Device::flex()),
            #[cfg(feature = "tch")]
            #[allow(deprecated)]
            Backend::Tch => Ok(Device::libtorch()),
            #[cfg(feature = "tch")]
            #[allow(deprecated)]
            Backend::TchCuda => Ok(Device::libtorch_cuda(0)),
            #[cfg(feature = "cuda")]
            Backend::Cuda => Ok(Device::cuda(0)),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Ok(Device::wgpu(Default::default())),
            #[allow(unreachable_patterns)]
            Backend::Tch | Backend::TchCuda => Err(missing("tch")),
            #[allow(unreachable_patterns)]
            Backend::Cuda => Err(missing("cuda")),
            #[allow(unreachable_patterns)]
            Backend::Wgpu => Err(missing("wgpu")),
        }
    }
}

/// The inference device of the backend chosen by `UAPA_BACKEND`, falling back to `flex`
/// (with a message on stderr) when that backend is unknown or not compiled in.
pub fn device() -> Device {
    match Backend::from_env().and_then(Backend::device) {
        Ok(d) => d,
        Err(e) => {
            static WARNED: std::sync::Once = std::sync::Once::new();
            WARNED.call_once(|| eprintln!("uapa: {e}; using flex"));
            Device::flex()
        }
    }
}

/// The training (autodiff) device over [`device`].
pub fn train_device() -> Device {
    device().autodiff()
}

/// Asks the C allocator to keep freed large buffers for reuse instead of returning them to
/// the operating system. Call once at program start.
///
/// Every training step allocates and frees the same tensors (hundreds of KiB to a few MiB
/// each). glibc serves each one above its mmap threshold with a fresh mapping and unmaps it
/// on free, so every step pays a page fault per 4 KiB of every such tensor. Raising the
/// mmap and trim thresholds to 1 GiB keeps them in the heap, where the next step reuses
/// them: an alignment step of the quick MLP ε-net runs ~10 % faster (`make bench-compare`).
/// The cost is that memory freed by a finished phase stays with the process. No effect
/// off glibc.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator tuning parameters; it is called before any
    // thread of ours allocates concurrently (program start), and a rejected value is ignored.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}
