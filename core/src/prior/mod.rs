//! The Beta prior model f_ξ (paper §4.3): its training objective and the special functions
//! it needs, and the transformer that outputs (α_τ, β_τ) per segment.
//!
//! May import: [`crate::data`] and [`crate::policy`] (its backend, shared layers and the
//! segments as windows).

pub mod comparator;
pub mod elbo;
pub mod model;
pub mod special;
