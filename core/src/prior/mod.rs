//! The Beta prior model f_ξ (paper §4.3): its training objective and the special functions
//! it needs. (The transformer that outputs (α_τ, β_τ) per segment follows.)

pub mod elbo;
pub mod special;
