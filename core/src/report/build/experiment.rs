//! The report of an `uapa experiment` folder.

use std::path::{Path, PathBuf};

use super::parts::{pointwise, read_text, reversal_rate};
use crate::report::figure::{Figure, Plot, Series};
use crate::report::table::{Cell, Table};
use crate::report::{Report, ReportError};
use crate::run::experiment::{read_result, ExperimentConfig};
use crate::run::follow::read_metrics;
use crate::run::pipeline::TrainResult;
use crate::run::tables::mean_std;

/// The report of an experiment folder: the results table, method comparison, noise
/// sensitivity, return per round and training curves.
pub fn experiment(dir: &Path) -> Result<Report, ReportError> {
    let text = read_text(&dir.join("experiment.toml"))?;
    let cfg: ExperimentConfig = toml::from_str(&text).map_err(|e| {
        ReportError::Input(format!("{}: {e}", dir.join("experiment.toml").display()))
    })?;
    let cells = cfg.cells().map_err(|e| ReportError::Input(e.to_string()))?;
    let mut done = Vec::new();
    for c in cells {
        let cdir = dir.join("cells").join(c.name());
        if let Some(r) = read_result(&cdir) {
            done.push((c, r, cdir));
        }
    }
    if done.is_empty() {
        return Err(ReportError::Input(format!(
            "{}: no finished cells yet (run `uapa experiment` first)",
            dir.display()
        )));
    }
    let mut methods = Vec::new();
    let mut noises = Vec::new();
    let mut seeds = Vec::new();
    for (c, _, _) in &done {
        // One arm per method, or per method and variant when the grid has variants.
        if !methods.contains(&c.arm()) {
            methods.push(c.arm());
        }
        if !noises.contains(&c.noise) {
            noises.push(c.noise.clone());
        }
        if !seeds.contains(&c.seed) {
            seeds.push(c.seed);
        }
    }
    let of = |m: &str, n: &str| -> Vec<&(crate::run::experiment::Cell, TrainResult, PathBuf)> {
        done.iter()
            .filter(|(c, _, _)| c.arm() == m && c.noise == n)
            .collect()
    };
    let last = |v: &Vec<f64>| v.last().copied().unwrap_or(f64::NAN);
    let stat = |m: &str, n: &str, f: &dyn Fn(&TrainResult) -> f64| {
        let xs: Vec<f64> = of(m, n)
            .iter()
            .map(|x| f(&x.1))
            .filter(|v| v.is_finite())
            .collect();
        (!xs.is_empty()).then(|| {
            let (mean, std) = mean_std(&xs);
            (mean, std, xs.len())
        })
    };
    // Manipulation results score success rates (Table 1), locomotion D4RL normalised scores.
    let score = if done.iter().any(|x| !x.1.success.is_empty()) {
        "success rate (%)"
    } else {
        "D4RL normalised score"
    };
    let mut figures = Vec::new();
    // Method comparison.
    figures.push(Figure {
        name: "method_comparison".into(),
        title: format!("Final {score} by method (mean ± std over seeds)"),
        x_label: "label noise".into(),
        y_label: score.into(),
        plot: Plot::Bars {
            categories: noises.clone(),
            series: methods
                .iter()
                .map(|m| {
                    (
                        m.clone(),
                        noises
                            .iter()
                            .map(|n| {
                                stat(m, n, &|r| last(&r.normalised))
                                    .map_or((f64::NAN, 0.0), |s| (s.0, s.1))
                            })
                            .collect(),
                    )
                })
                .collect(),
        },
    });
    let rates: Vec<Option<f64>> = noises.iter().map(|n| reversal_rate(n)).collect();
    if noises.len() > 1 && rates.iter().all(Option::is_some) {
        figures.push(Figure {
            name: "noise_sensitivity".into(),
            title: format!("Noise sensitivity: final {score} vs reversal rate"),
            x_label: "reversal rate r (%)".into(),
            y_label: score.into(),
            plot: Plot::Lines {
                series: methods
                    .iter()
                    .map(|m| {
                        let pts: Vec<(f64, f64, f64)> = noises
                            .iter()
                            .zip(&rates)
                            .filter_map(|(n, r)| {
                                stat(m, n, &|x| last(&x.normalised))
                                    .map(|s| (100.0 * r.unwrap(), s.0, s.1))
                            })
                            .collect();
                        Series {
                            name: m.clone(),
                            points: pts.iter().map(|p| (p.0, p.1)).collect(),
                            band: Some(pts.iter().map(|p| p.2).collect()),
                        }
                    })
                    .collect(),
                vlines: vec![],
                diagonal: false,
            },
        });
    }
    // Return (or, for manipulation, success rate) per round (first noise setting), round 0
    // = the BC reference.
    let n0 = &noises[0];
    let by_success = score != "D4RL normalised score";
    let per_round = |r: &TrainResult| -> Vec<f64> {
        if by_success {
            let mut v = vec![r.reference_success.map_or(f64::NAN, |x| 100.0 * x)];
            v.extend(r.success.iter().map(|x| 100.0 * x));
            v
        } else {
            let mut v = vec![r.reference_return.unwrap_or(f64::NAN)];
            v.extend(&r.returns);
            v
        }
    };
    let what = if by_success { "Success rate" } else { "Return" };
    figures.push(Figure {
        name: if by_success {
            "success_per_round"
        } else {
            "return_per_round"
        }
        .into(),
        title: format!("{what} per round ({n0}; mean ± std over seeds)"),
        x_label: "round (0 = BC reference)".into(),
        y_label: if by_success {
            "success rate (%)"
        } else {
            "episode return"
        }
        .into(),
        plot: Plot::Lines {
            series: methods
                .iter()
                .map(|m| {
                    let runs: Vec<Vec<f64>> = of(m, n0).iter().map(|x| per_round(&x.1)).collect();
                    let pw = pointwise(&runs);
                    Series {
                        name: m.clone(),
                        points: pw
                            .iter()
                            .enumerate()
                            .map(|(i, p)| (i as f64, p.0))
                            .collect(),
                        band: Some(pw.iter().map(|p| p.1).collect()),
                    }
                })
                .collect(),
            vlines: vec![],
            diagonal: false,
        },
    });
    // Training curves: total loss per method (mean over seeds), round boundaries marked.
    let steps = cfg.base.align.steps;
    let rounds = done.iter().map(|x| x.1.returns.len()).max().unwrap_or(0);
    figures.push(Figure {
        name: "training_curves".into(),
        title: format!("Alignment loss per step ({n0}; mean over seeds)"),
        x_label: "optimiser step (all rounds)".into(),
        y_label: "total loss".into(),
        plot: Plot::Lines {
            series: methods
                .iter()
                .map(|m| {
                    let runs: Vec<Vec<(f64, f64)>> = of(m, n0)
                        .iter()
                        .map(|x| {
                            read_metrics(&x.2)
                                .iter()
                                .map(|k| (k.step as f64, k.loss))
                                .collect()
                        })
                        .collect();
                    let ys: Vec<Vec<f64>> = runs
                        .iter()
                        .map(|r| r.iter().map(|p| p.1).collect())
                        .collect();
                    let pw = pointwise(&ys);
                    Series {
                        name: m.clone(),
                        points: runs
                            .first()
                            .map(|r| r.iter().zip(&pw).map(|(p, s)| (p.0, s.0)).collect())
                            .unwrap_or_default(),
                        band: None,
                    }
                })
                .collect(),
            vlines: (1..rounds).map(|r| (r * steps) as f64).collect(),
            diagonal: false,
        },
    });
    let mut header = vec!["method".to_string()];
    header.extend(noises.iter().cloned());
    let table = |name: &str, caption: &str, f: &dyn Fn(&TrainResult) -> f64, decimals| Table {
        name: name.into(),
        caption: caption.into(),
        header: header.clone(),
        rows: methods
            .iter()
            .map(|m| {
                let mut row = vec![Cell::Text(m.clone())];
                row.extend(noises.iter().map(|n| match stat(m, n, f) {
                    Some((mean, std, n)) => Cell::Stat { mean, std, n },
                    None => Cell::Empty,
                }));
                row
            })
            .collect(),
        decimals,
    };
    let mut tables = vec![
        table(
            "normalised",
            &format!("Final {score} after the last round, mean ± std over seeds (best in bold)"),
            &|r| last(&r.normalised),
            1,
        ),
        table(
            "returns",
            "Final episode return after the last round, mean ± std over seeds (best in bold)",
            &|r| last(&r.returns),
            0,
        ),
        if by_success {
            table(
                "reference",
                "Success rate (%) of the BC reference before alignment (the diffusion or Gaussian-mixture policy each method starts from), mean ± std over seeds",
                &|r| r.reference_success.map_or(f64::NAN, |x| 100.0 * x),
                0,
            )
        } else {
            table(
                "reference",
                "Return of the BC reference before alignment (the diffusion or Gaussian-mixture policy each method starts from), mean ± std over seeds",
                &|r| r.reference_return.unwrap_or(f64::NAN),
                0,
            )
        },
    ];
    // What a study reads beside the results: paired differences and the instruments.
    tables.extend(super::study::difference_tables(&done));
    tables.extend(super::study::instruments_table(&done));
    figures.extend(super::study::difference_figure(&done));
    let mut inputs = vec![dir.join("experiment.toml")];
    inputs.extend(done.iter().map(|x| x.2.join("results.json")));
    Ok(Report {
        title: format!(
            "Experiment: {}",
            dir.file_name()
                .map_or("".into(), |n| n.to_string_lossy().into_owned())
        ),
        summary: format!(
            "{} finished cells: methods {}, noise {}, seeds {:?}, on {} ({} rounds of {} steps).",
            done.len(),
            methods
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>()
                .join(", "),
            noises.join(", "),
            seeds,
            cfg.base.data.env,
            rounds,
            steps
        ),
        figures,
        tables,
        inputs,
        seeds,
        config: Some(text),
    })
}
