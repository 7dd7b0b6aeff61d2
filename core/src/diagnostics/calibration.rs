//! Calibration of any predictor of P(a ≻ b): reliability bins, ECE and Brier score.
//!
//! Outcomes may be soft (a tie is 0.5). Bins are equal-width on [0, 1]; a prediction of
//! exactly 1 falls in the last bin. ECE = Σ_bins (n_b / N) · |mean outcome − mean prediction|.

use serde::Serialize;

/// One reliability bin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bin {
    /// Lower edge.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Predictions in the bin.
    pub count: usize,
    /// Their mean prediction.
    pub mean_prediction: f64,
    /// Their mean outcome.
    pub mean_outcome: f64,
}

/// Calibration summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// Bins in order (empty bins included, with count 0).
    pub bins: Vec<Bin>,
    /// Expected calibration error.
    pub ece: f64,
    /// Mean squared error of the predictions.
    pub brier: f64,
    /// Number of predictions.
    pub n: usize,
}

/// Why calibration could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// The two lists differ in length.
    #[error("{0} predictions but {1} outcomes")]
    Length(usize, usize),
    /// A value outside [0, 1] or not finite.
    #[error("{what} {index} is {value}, expected a probability in [0, 1]")]
    Range {
        /// `prediction` or `outcome`.
        what: &'static str,
        /// Position.
        index: usize,
        /// The value.
        value: f64,
    },
    /// No data or no bins.
    #[error("need at least one prediction and one bin")]
    Empty,
}

/// Reliability diagram data, ECE and Brier score of `pred` against `outcome`.
pub fn calibration(
    pred: &[f64],
    outcome: &[f64],
    bins: usize,
) -> Result<Calibration, CalibrationError> {
    if pred.len() != outcome.len() {
        return Err(CalibrationError::Length(pred.len(), outcome.len()));
    }
    if pred.is_empty() || bins == 0 {
        return Err(CalibrationError::Empty);
    }
    for (what, xs) in [("prediction", pred), ("outcome", outcome)] {
        if let Some((index, &value)) = xs
            .iter()
            .enumerate()
            .find(|(_, x)| !(0.0..=1.0).contains(*x))
        {
            return Err(CalibrationError::Range { what, index, value });
        }
    }
    let mut n = vec![0usize; bins];
    let mut sp = vec![0.0; bins];
    let mut so = vec![0.0; bins];
    let mut brier = 0.0;
    for (&p, &o) in pred.iter().zip(outcome) {
        let b = ((p * bins as f64) as usize).min(bins - 1);
        n[b] += 1;
        sp[b] += p;
        so[b] += o;
        brier += (p - o) * (p - o);
    }
    let total = pred.len() as f64;
    let mut ece = 0.0;
    let out = (0..bins)
        .map(|b| {
            let (mp, mo) = if n[b] > 0 {
                (sp[b] / n[b] as f64, so[b] / n[b] as f64)
            } else {
                (0.0, 0.0)
            };
            ece += n[b] as f64 / total * (mo - mp).abs();
            Bin {
                lo: b as f64 / bins as f64,
                hi: (b + 1) as f64 / bins as f64,
                count: n[b],
                mean_prediction: mp,
                mean_outcome: mo,
            }
        })
        .collect();
    Ok(Calibration {
        bins: out,
        ece,
        brier: brier / total,
        n: pred.len(),
    })
}
