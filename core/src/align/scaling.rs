//! Rescaling of the fitted Beta priors before alignment uses them (issue 21, difference 3).
//!
//! Eq. 16 uses the ELBO prior's (α_τ, β_τ) as they come (`none`). With 16 votes a pair the
//! prior is about Beta(15, 3), whose term pulls ~13–18× harder on θ than the likelihood
//! does, so two documented alternatives bound its strength:
//!
//! - `range:LO:HI`, the public code's squash, simplified: the density's parameters
//!   p = α_τ + 1 and β_τ + 1 of all segments, pooled, are clamped at their mean + 3 standard
//!   deviations and mapped affinely from their [min, max] onto [LO, HI] (`range:1:3` gives
//!   densities Beta(1…3, 1…3)). The public code maps each of its four tensors (α, β of the
//!   firsts and of the seconds) from its own range with a factor of the pooled one; one map
//!   for all keeps a segment's prior the same whichever side of a pair it is on.
//! - `total:K`: where α_τ + β_τ > K both are scaled by K / (α_τ + β_τ): the prior mean
//!   α_τ / (α_τ + β_τ) is kept and its strength capped.
//!
//! Imports nothing of the crate.

use std::fmt;
use std::str::FromStr;

/// How fitted priors are rescaled (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PriorScaling {
    /// As fitted (the paper).
    #[default]
    None,
    /// The density's parameters mapped onto [lo, hi] (the public code's squash).
    Range {
        /// Lower end, above 0.
        lo: f64,
        /// Upper end, above `lo`.
        hi: f64,
    },
    /// α_τ + β_τ capped at this value, the mean kept.
    Total(f64),
}

impl PriorScaling {
    /// The priors `p` ((α_τ, β_τ) per segment) rescaled.
    pub fn apply(&self, p: &[(f64, f64)]) -> Vec<(f64, f64)> {
        match *self {
            PriorScaling::None => p.to_vec(),
            PriorScaling::Total(k) => p
                .iter()
                .map(|&(a, b)| {
                    let s = a + b;
                    if s > k {
                        (a * k / s, b * k / s)
                    } else {
                        (a, b)
                    }
                })
                .collect(),
            PriorScaling::Range { lo, hi } => {
                let pooled: Vec<f64> = p.iter().flat_map(|&(a, b)| [a + 1.0, b + 1.0]).collect();
                if pooled.is_empty() {
                    return Vec::new();
                }
                let n = pooled.len() as f64;
                let mean = pooled.iter().sum::<f64>() / n;
                // Sample standard deviation (n − 1), as the public code's `torch.std`.
                let var =
                    pooled.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
                let cap = mean + 3.0 * var.sqrt();
                let clamped = |v: f64| v.min(cap);
                let (min, max) = pooled
                    .iter()
                    .map(|&v| clamped(v))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    });
                let map = |v: f64| {
                    if max > min {
                        lo + (clamped(v) - min) * (hi - lo) / (max - min)
                    } else {
                        lo
                    }
                };
                p.iter()
                    .map(|&(a, b)| (map(a + 1.0) - 1.0, map(b + 1.0) - 1.0))
                    .collect()
            }
        }
    }
}

impl fmt::Display for PriorScaling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PriorScaling::None => write!(f, "none"),
            PriorScaling::Range { lo, hi } => write!(f, "range:{lo}:{hi}"),
            PriorScaling::Total(k) => write!(f, "total:{k}"),
        }
    }
}

const FORMS: &str = "expected `none`, `range:LO:HI` (0 < LO < HI, e.g. `range:1:3`, the public \
                     code's) or `total:K` (K > 0)";

impl FromStr for PriorScaling {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.trim().split(':').collect();
        let num = |x: &str| -> Result<f64, String> {
            x.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    format!("prior scaling `{s}`: `{x}` is not a finite number; {FORMS}")
                })
        };
        match parts.as_slice() {
            ["none"] => Ok(PriorScaling::None),
            ["range", lo, hi] => {
                let (lo, hi) = (num(lo)?, num(hi)?);
                if lo > 0.0 && hi > lo {
                    Ok(PriorScaling::Range { lo, hi })
                } else {
                    Err(format!("prior scaling `{s}`: {FORMS}"))
                }
            }
            ["total", k] => {
                let k = num(k)?;
                if k > 0.0 {
                    Ok(PriorScaling::Total(k))
                } else {
                    Err(format!("prior scaling `{s}`: {FORMS}"))
                }
            }
            _ => Err(format!("unknown prior scaling `{s}`: {FORMS}")),
        }
    }
}

impl serde::Serialize for PriorScaling {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for PriorScaling {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forms_round_trip_and_bad_ones_are_named() {
        for s in ["none", "range:1:3", "total:4"] {
            let p: PriorScaling = s.parse().unwrap();
            assert_eq!(p.to_string(), s);
        }
        for s in [
            "range:3:1",
            "range:0:2",
            "total:0",
            "total:nan",
            "clip:2",
            "range:1",
        ] {
            let e = s.parse::<PriorScaling>().unwrap_err();
            assert!(e.contains(s) && e.contains("range:LO:HI"), "{e}");
        }
    }
}
