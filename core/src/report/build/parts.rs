//! What the reports share: reading files, per-round summaries, noise settings, Beta
//! densities and reliability curves.

use std::path::Path;

use crate::diagnostics::beta::BetaPosterior;
use crate::report::figure::{Figure, Plot, Series};
use crate::report::ReportError;
use crate::run::tables::mean_std;

pub(super) fn read_text(p: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(p).map_err(|e| crate::io::ReadError::io(p, e).into())
}

/// Mean and std per index over several equally long vectors.
pub(super) fn pointwise(vs: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = vs.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|i| mean_std(&vs.iter().map(|v| v[i]).collect::<Vec<_>>()))
        .collect()
}

pub(super) fn reversal_rate(noise: &str) -> Option<f64> {
    match crate::labels::annotators::Noise::parse(noise).ok()? {
        crate::labels::annotators::Noise::Reversal { rate, .. } => Some(rate),
        _ => None,
    }
}

/// Binned reliability: (mean predicted, observed frequency) per non-empty bin of 10, and the
/// expected calibration error Σ (n_b / N)·|pred_b − obs_b|.
pub fn reliability(pred_obs: &[(f64, f64)]) -> (Vec<(f64, f64)>, f64) {
    let mut bins = vec![(0.0, 0.0, 0usize); 10];
    for &(p, o) in pred_obs {
        let b = ((p * 10.0) as usize).min(9);
        bins[b].0 += p;
        bins[b].1 += o;
        bins[b].2 += 1;
    }
    let n = pred_obs.len().max(1) as f64;
    let mut ece = 0.0;
    let mut pts = Vec::new();
    for (p, o, k) in bins {
        if k > 0 {
            let (mp, mo) = (p / k as f64, o / k as f64);
            ece += k as f64 / n * (mp - mo).abs();
            pts.push((mp, mo));
        }
    }
    (pts, ece)
}

pub(super) fn beta_pdfs(name: &str, title: &str, chosen: &[(String, f64, f64)]) -> Figure {
    Figure {
        name: name.into(),
        title: title.into(),
        x_label: "φ(τ) = P(τ beats the average segment)".into(),
        y_label: "density".into(),
        plot: Plot::Lines {
            series: chosen
                .iter()
                .filter_map(|(label, a, b)| {
                    let d = BetaPosterior::new(*a, *b)?;
                    Some(Series {
                        name: format!("{label}: Beta({a:.1}, {b:.1})"),
                        points: (1..200)
                            .map(|i| {
                                let x = i as f64 / 200.0;
                                (x, d.pdf(x).min(50.0))
                            })
                            .collect(),
                        band: None,
                    })
                })
                .collect(),
            vlines: vec![],
            diagonal: false,
        },
    }
}

/// Picks the two most and two least certain (lowest / highest variance) of `ab`.
pub(super) fn most_and_least_certain(ab: &[(f64, f64)], what: &str) -> Vec<(String, f64, f64)> {
    let mut idx: Vec<usize> = (0..ab.len())
        .filter(|&i| ab[i].0 > 0.0 && ab[i].1 > 0.0)
        .collect();
    let var = |i: usize| {
        let (a, b) = ab[i];
        a * b / ((a + b).powi(2) * (a + b + 1.0))
    };
    idx.sort_by(|&x, &y| var(x).total_cmp(&var(y)).then(x.cmp(&y)));
    let mut out = Vec::new();
    for &i in idx.iter().take(2) {
        out.push((format!("most certain {what} {i}"), ab[i].0, ab[i].1));
    }
    for &i in idx.iter().rev().take(2) {
        out.push((format!("least certain {what} {i}"), ab[i].0, ab[i].1));
    }
    out
}
