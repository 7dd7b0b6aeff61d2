//! Preference alignment of a policy against a frozen reference (paper §4): Diff-CPL,
//! Diff-UAPA and the baselines, over iterative rounds.

pub mod data;
pub mod loss;
pub mod method;
pub mod protocol;
pub mod train;
