//! Settings shared by every diagnostic, validated once.

use std::collections::BTreeMap;

use crate::data::prefs::PreferenceSet;

/// How votes are counted. Defaults: prior Beta(1, 1) (the paper's α0 = β0 = 1), a tie
/// counts half a win and half a loss for both segments, every group and round weighs 1,
/// credible intervals hold 95 %.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Prior Beta(α0, β0).
    pub prior: (f64, f64),
    /// Share of a tie vote credited to each side as a win (0 ignores ties, 0.5 splits them).
    pub tie_weight: f64,
    /// Weight per group name (default 1).
    pub group_weights: BTreeMap<String, f64>,
    /// Weight per round (default 1).
    pub round_weights: BTreeMap<u16, f64>,
    /// Mass of credible intervals.
    pub mass: f64,
    /// Suspects need at least this many decisive votes from the other groups.
    pub min_other_votes: u32,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            prior: (1.0, 1.0),
            tie_weight: 0.5,
            group_weights: BTreeMap::new(),
            round_weights: BTreeMap::new(),
            mass: 0.95,
            min_other_votes: 1,
        }
    }
}

/// An option that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptionsError {
    /// Prior parameters must be positive.
    #[error("the prior Beta({0}, {1}) needs both parameters > 0")]
    Prior(f64, f64),
    /// Tie weight outside [0, 1].
    #[error("tie weight {0} must lie in [0, 1]")]
    TieWeight(f64),
    /// A negative or non-finite weight.
    #[error("weight {1} for {0} must be finite and >= 0")]
    Weight(String, f64),
    /// A weight names a group the set does not have.
    #[error("no group named `{0}` in this preference set (groups: {1})")]
    UnknownGroup(String, String),
    /// Interval mass outside (0, 1).
    #[error("credible mass {0} must lie strictly between 0 and 1")]
    Mass(f64),
}

/// Options checked against one preference set: weights resolved to group indices.
#[derive(Debug, Clone)]
pub struct Validated {
    /// The options as given.
    pub opts: Options,
    group_w: Vec<f64>,
}

impl Options {
    /// Checks the options against `set`.
    pub fn validate(&self, set: &PreferenceSet) -> Result<Validated, OptionsError> {
        let (a, b) = self.prior;
        if !(a > 0.0 && b > 0.0 && a.is_finite() && b.is_finite()) {
            return Err(OptionsError::Prior(a, b));
        }
        if !(0.0..=1.0).contains(&self.tie_weight) {
            return Err(OptionsError::TieWeight(self.tie_weight));
        }
        if !(self.mass > 0.0 && self.mass < 1.0) {
            return Err(OptionsError::Mass(self.mass));
        }
        let mut group_w = vec![1.0; set.groups.len()];
        for (name, &w) in &self.group_weights {
            if !(w >= 0.0 && w.is_finite()) {
                return Err(OptionsError::Weight(format!("group `{name}`"), w));
            }
            let g = set.group_id(name).ok_or_else(|| {
                let names: Vec<&str> = set.groups.iter().map(|g| g.name.as_str()).collect();
                OptionsError::UnknownGroup(name.clone(), names.join(", "))
            })?;
            group_w[g as usize] = w;
        }
        for (r, &w) in &self.round_weights {
            if !(w >= 0.0 && w.is_finite()) {
                return Err(OptionsError::Weight(format!("round {r}"), w));
            }
        }
        Ok(Validated {
            opts: self.clone(),
            group_w,
        })
    }
}

impl Validated {
    /// Weight of one vote of group `g` in round `r`.
    pub fn weight(&self, g: u16, r: u16) -> f64 {
        self.group_w[g as usize] * self.opts.round_weights.get(&r).copied().unwrap_or(1.0)
    }
}
