//! Building a [`Report`] from an experiment folder, an alignment run or a preference set.

use std::path::{Path, PathBuf};

use super::figure::{Figure, Plot, Series};
use super::table::{Cell, Table};
use super::{Report, ReportError};
use crate::data::prefs::PreferenceSet;
use crate::diagnostics::beta::BetaPosterior;
use crate::run::experiment::{mean_std, read_result, ExperimentConfig};
use crate::run::follow::{read_metrics, read_round};
use crate::run::pipeline::{TrainConfig, TrainResult};

/// What a path holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// An `uapa experiment` folder.
    Experiment(PathBuf),
    /// An `uapa train` run directory.
    Run(PathBuf),
    /// Label files or a preference set.
    Prefs(PathBuf),
}

/// Detects what `path` holds.
pub fn detect(path: &Path) -> Result<Input, ReportError> {
    if path.join("experiment.toml").is_file() {
        Ok(Input::Experiment(path.into()))
    } else if path.join("results.json").is_file() && path.join("rounds").is_dir() {
        Ok(Input::Run(path.into()))
    } else if path.exists() {
        Ok(Input::Prefs(path.into()))
    } else {
        Err(ReportError::Input(format!(
            "{} does not exist; give an experiment folder, a run directory (uapa train) or labels",
            path.display()
        )))
    }
}

/// The report of an input.
pub fn build(input: &Input, dataset: Option<&Path>) -> Result<Report, ReportError> {
    match input {
        Input::Experiment(d) => experiment(d),
        Input::Run(d) => run(d),
        Input::Prefs(p) => prefs(p, dataset),
    }
}

fn read_text(p: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(p).map_err(|e| crate::io::ReadError::io(p, e).into())
}

/// Mean and std per index over several equally long vectors.
fn pointwise(vs: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = vs.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|i| mean_std(&vs.iter().map(|v| v[i]).collect::<Vec<_>>()))
        .collect()
}

fn reversal_rate(noise: &str) -> Option<f64> {
    match crate::labels::annotators::Noise::parse(noise).ok()? {
        crate::labels::annotators::Noise::Reversal { rate, .. } => Some(rate),
        _ => None,
    }
}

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
        if !methods.contains(&c.method) {
            methods.push(c.method);
        }
        if !noises.contains(&c.noise) {
            noises.push(c.noise.clone());
        }
        if !seeds.contains(&c.seed) {
            seeds.push(c.seed);
        }
    }
    let of = |m, n: &str| -> Vec<&(crate::run::experiment::Cell, TrainResult, PathBuf)> {
        done.iter()
            .filter(|(c, _, _)| c.method == m && c.noise == n)
            .collect()
    };
    let last = |v: &Vec<f64>| v.last().copied().unwrap_or(f64::NAN);
    let stat = |m, n: &str, f: &dyn Fn(&TrainResult) -> f64| {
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
                .map(|&m| {
                    (
                        m.name().to_string(),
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
                    .map(|&m| {
                        let pts: Vec<(f64, f64, f64)> = noises
                            .iter()
                            .zip(&rates)
                            .filter_map(|(n, r)| {
                                stat(m, n, &|x| last(&x.normalised))
                                    .map(|s| (100.0 * r.unwrap(), s.0, s.1))
                            })
                            .collect();
                        Series {
                            name: m.name().into(),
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
                .map(|&m| {
                    let runs: Vec<Vec<f64>> = of(m, n0).iter().map(|x| per_round(&x.1)).collect();
                    let pw = pointwise(&runs);
                    Series {
                        name: m.name().into(),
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
                .map(|&m| {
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
                        name: m.name().into(),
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
            .map(|&m| {
                let mut row = vec![Cell::Text(m.name().into())];
                row.extend(noises.iter().map(|n| match stat(m, n, f) {
                    Some((mean, std, n)) => Cell::Stat { mean, std, n },
                    None => Cell::Empty,
                }));
                row
            })
            .collect(),
        decimals,
    };
    let tables = vec![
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
                .map(|m| m.name())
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

fn beta_pdfs(name: &str, title: &str, chosen: &[(String, f64, f64)]) -> Figure {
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
fn most_and_least_certain(ab: &[(f64, f64)], what: &str) -> Vec<(String, f64, f64)> {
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

/// The report of one alignment run.
pub fn run(dir: &Path) -> Result<Report, ReportError> {
    let text = read_text(&dir.join("config.toml"))?;
    let mut t: toml::Table = toml::from_str(&text)
        .map_err(|e| ReportError::Input(format!("{}: {e}", dir.join("config.toml").display())))?;
    let run_info = t.remove("run");
    let cfg: TrainConfig = toml::Value::Table(t)
        .try_into()
        .map_err(|e| ReportError::Input(format!("{}: {e}", dir.join("config.toml").display())))?;
    let res: TrainResult = serde_json::from_str(&read_text(&dir.join("results.json"))?)
        .map_err(|e| ReportError::Input(format!("{}: {e}", dir.join("results.json").display())))?;
    let ms = read_metrics(dir);
    let steps = cfg.align.steps;
    let nr = res.returns.len().max(res.contradicting.len());
    let mut figures = Vec::new();
    let term = |k: &str| -> Vec<(f64, f64)> {
        ms.iter()
            .filter_map(|m| m.terms.get(k).map(|v| (m.step as f64, *v)))
            .collect()
    };
    let mut series = vec![Series {
        name: "total".into(),
        points: ms.iter().map(|m| (m.step as f64, m.loss)).collect(),
        band: None,
    }];
    for k in ["mle", "prior", "bc"] {
        let p = term(k);
        if p.iter().any(|x| x.1 != 0.0) {
            series.push(Series {
                name: k.into(),
                points: p,
                band: None,
            });
        }
    }
    figures.push(Figure {
        name: "training_curves".into(),
        title: format!(
            "{} loss terms per step (round boundaries marked)",
            res.method
        ),
        x_label: "optimiser step (all rounds)".into(),
        y_label: "loss".into(),
        plot: Plot::Lines {
            series,
            vlines: (1..nr).map(|r| (r * steps) as f64).collect(),
            diagonal: false,
        },
    });
    let mut rets = vec![(0.0, res.reference_return.unwrap_or(f64::NAN))];
    rets.extend(
        res.returns
            .iter()
            .enumerate()
            .map(|(i, &r)| ((i + 1) as f64, r)),
    );
    let mut band = vec![0.0];
    band.extend(&res.return_std);
    figures.push(Figure {
        name: "return_per_round".into(),
        title: format!("{} return per round (± std over episodes)", res.method),
        x_label: "round (0 = BC reference)".into(),
        y_label: "episode return".into(),
        plot: Plot::Lines {
            series: vec![Series {
                name: res.method.clone(),
                points: rets,
                band: Some(band),
            }],
            vlines: vec![],
            diagonal: false,
        },
    });
    let last = (0..nr).rev().find_map(|r| read_round(dir, r));
    // Segment returns from the dataset and labels named in config.toml, when readable.
    let seg_returns = run_info.as_ref().and_then(|ri| {
        let ds = ri.get("dataset")?.as_str()?;
        let labels: Vec<PathBuf> = ri
            .get("labels")?
            .as_array()?
            .iter()
            .filter_map(|x| x.as_array()?.first()?.as_str().map(PathBuf::from))
            .collect();
        let crate::io::inspect::Loaded::Store { store, .. } =
            crate::io::inspect::load(Path::new(ds)).ok()?
        else {
            return None;
        };
        let (set, _) = crate::io::inspect::load_preferences(&labels, &Default::default()).ok()?;
        crate::diagnostics::posteriors::segment_returns(&set, &store).ok()?
    });
    if let Some(rf) = &last {
        let ab: Vec<(f64, f64)> = rf.segments.iter().map(|s| (s.alpha, s.beta)).collect();
        if ab.iter().any(|x| x.0.is_finite()) {
            figures.push(beta_pdfs(
                "beta_pdfs",
                "Beta priors of the most and least certain segments",
                &most_and_least_certain(&ab, "segment"),
            ));
            let mv: Vec<(f64, f64)> = ab
                .iter()
                .filter(|x| x.0.is_finite())
                .map(|&(a, b)| (a / (a + b), a * b / ((a + b).powi(2) * (a + b + 1.0))))
                .collect();
            figures.push(Figure {
                name: "mean_variance".into(),
                title: "Beta prior mean vs variance per segment".into(),
                x_label: "prior mean of φ(τ)".into(),
                y_label: "prior variance of φ(τ)".into(),
                plot: Plot::Scatter {
                    groups: vec![("segments".into(), mv)],
                    values: seg_returns.clone().filter(|r| r.len() == ab.len()),
                    color_label: "segment return".into(),
                },
            });
        }
        let all: Vec<f64> = rf.pairs.iter().map(|p| p.margin).collect();
        let bad: Vec<f64> = rf
            .pairs
            .iter()
            .filter(|p| p.contradicts)
            .map(|p| p.margin)
            .collect();
        figures.push(Figure {
            name: "regret_margins".into(),
            title: "Regret margins A(first) − A(second) after the last round".into(),
            x_label: "regret margin (implicit advantage units)".into(),
            y_label: "pairs".into(),
            plot: Plot::Histogram {
                series: vec![
                    ("all pairs".into(), all),
                    ("contradicting the votes".into(), bad),
                ],
                bins: 30,
            },
        });
        if let Some(sr) = &seg_returns {
            let pts: Vec<(f64, f64)> = rf
                .pairs
                .iter()
                .filter(|p| (p.first as usize) < sr.len() && (p.second as usize) < sr.len())
                .map(|p| (sr[p.first as usize] - sr[p.second as usize], p.margin))
                .collect();
            figures.push(Figure {
                name: "margin_vs_return_gap".into(),
                title: "Regret margin vs ground-truth return gap".into(),
                x_label: "return(first) − return(second)".into(),
                y_label: "regret margin".into(),
                plot: Plot::Scatter {
                    groups: vec![("pairs".into(), pts)],
                    values: None,
                    color_label: String::new(),
                },
            });
        }
        // Calibration of P(first ≻ second) against the votes.
        let implicit: Vec<(f64, f64)> = rf
            .pairs
            .iter()
            .map(|p| (1.0 / (1.0 + (-p.margin).exp()), p.y))
            .collect();
        let (ip, ie) = reliability(&implicit);
        let mut series = vec![Series {
            name: format!("implicit reward σ(margin) (ECE {ie:.3})"),
            points: ip,
            band: None,
        }];
        if ab.iter().all(|x| x.0.is_finite()) && !ab.is_empty() {
            let prior: Vec<(f64, f64)> = rf
                .pairs
                .iter()
                .filter_map(|p| {
                    let (fa, fb) = (p.first as usize, p.second as usize);
                    let a = BetaPosterior::new(ab.get(fa)?.0, ab.get(fa)?.1)?;
                    let b = BetaPosterior::new(ab.get(fb)?.0, ab.get(fb)?.1)?;
                    Some((a.prob_greater(&b), p.y))
                })
                .collect();
            let (pp, pe) = reliability(&prior);
            series.push(Series {
                name: format!("Beta prior P(φ₁ > φ₂) (ECE {pe:.3})"),
                points: pp,
                band: None,
            });
        }
        figures.push(Figure {
            name: "calibration".into(),
            title: "Calibration against the last round's votes".into(),
            x_label: "predicted P(first ≻ second)".into(),
            y_label: "observed share of votes for first".into(),
            plot: Plot::Lines {
                series,
                vlines: vec![],
                diagonal: true,
            },
        });
    }
    let rows = (0..nr)
        .map(|r| {
            let one = |v: &Vec<f64>, s: Option<&Vec<f64>>| match v.get(r) {
                Some(&m) => Cell::Stat {
                    mean: m,
                    std: s.and_then(|s| s.get(r).copied()).unwrap_or(0.0),
                    n: cfg.eval.episodes,
                },
                None => Cell::Empty,
            };
            vec![
                Cell::Text(format!("{r}")),
                one(&res.returns, Some(&res.return_std)),
                one(&res.normalised, None),
                match res.contradicting.get(r) {
                    Some(&c) => Cell::Text(format!("{:.1} %", 100.0 * c)),
                    None => Cell::Empty,
                },
            ]
        })
        .collect();
    let tables = vec![Table {
        name: "rounds".into(),
        caption: format!("{} per round: return (± std over episodes), normalised score, share of pairs whose margin contradicts the votes", res.method),
        header: vec!["round".into(), "return".into(), "normalised".into(), "contradicting".into()],
        rows,
        decimals: 1,
    }];
    let mut inputs = vec![
        dir.join("config.toml"),
        dir.join("results.json"),
        dir.join("metrics.jsonl"),
    ];
    if let Some(ri) = &run_info {
        if let Some(ds) = ri.get("dataset").and_then(|x| x.as_str()) {
            inputs.push(PathBuf::from(ds));
        }
    }
    Ok(Report {
        title: format!("Run: {} (seed {}, {})", res.method, res.seed, res.env),
        summary: format!(
            "{} rounds of {} steps; reference return {}; final return {}.",
            nr,
            steps,
            res.reference_return
                .map_or("–".into(), |x| format!("{x:.1}")),
            res.returns.last().map_or("–".into(), |x| format!("{x:.1}"))
        ),
        figures,
        tables,
        inputs,
        seeds: vec![res.seed],
        config: Some(text),
    })
}

/// The report of a preference set (or label files): vote disagreement, group agreement and
/// reliability, and the conjugate posteriors of segments.
pub fn prefs(path: &Path, dataset: Option<&Path>) -> Result<Report, ReportError> {
    let (set, _): (PreferenceSet, _) =
        crate::io::inspect::load_preferences(&[path.to_path_buf()], &Default::default())
            .map_err(|e| ReportError::Input(e.to_string()))?;
    let store = match dataset {
        Some(d) => match crate::io::inspect::load(d)? {
            crate::io::inspect::Loaded::Store { store, .. } => Some(store),
            _ => {
                return Err(ReportError::Input(format!(
                    "{} is not a dataset",
                    d.display()
                )))
            }
        },
        None => None,
    };
    let rep = crate::diagnostics::diagnose(&set, store.as_deref(), &Default::default())
        .map_err(|e| ReportError::Input(e.to_string()))?;
    let mut figures = vec![Figure {
        name: "vote_entropy".into(),
        title: "Vote disagreement per pair".into(),
        x_label: "entropy of (first, second, tie) vote shares (bits)".into(),
        y_label: "pairs".into(),
        plot: Plot::Histogram {
            series: vec![(
                "pairs".into(),
                rep.pairs.iter().map(|p| p.entropy_bits).collect(),
            )],
            bins: 20,
        },
    }];
    let names: Vec<String> = rep.groups.iter().map(|g| g.name.clone()).collect();
    figures.push(Figure {
        name: "group_agreement".into(),
        title: "Agreement with the other groups and Dawid–Skene reliability".into(),
        x_label: "annotator group".into(),
        y_label: "share (0–1)".into(),
        plot: Plot::Bars {
            categories: names.clone(),
            series: vec![
                (
                    "agreement with the others".into(),
                    rep.groups
                        .iter()
                        .map(|g| (g.agreement.unwrap_or(f64::NAN), 0.0))
                        .collect(),
                ),
                (
                    "Dawid–Skene reliability".into(),
                    rep.dawid_skene
                        .reliability
                        .iter()
                        .map(|&r| (r, 0.0))
                        .collect(),
                ),
            ],
        },
    });
    let ab: Vec<(f64, f64)> = rep
        .segments
        .iter()
        .map(|s| (s.posterior.alpha, s.posterior.beta))
        .collect();
    figures.push(beta_pdfs(
        "beta_pdfs",
        "Conjugate posteriors of the most and least certain segments",
        &most_and_least_certain(&ab, "segment"),
    ));
    figures.push(Figure {
        name: "mean_variance".into(),
        title: "Posterior mean vs variance per segment".into(),
        x_label: "posterior mean".into(),
        y_label: "posterior variance".into(),
        plot: Plot::Scatter {
            groups: vec![(
                "segments".into(),
                rep.segments
                    .iter()
                    .map(|s| (s.posterior.mean(), s.posterior.variance()))
                    .collect(),
            )],
            values: rep.segment_returns.clone(),
            color_label: "segment return".into(),
        },
    });
    let tables = vec![Table {
        name: "groups".into(),
        caption:
            "Annotator groups: votes, tie rate, agreement with the others, Dawid–Skene reliability"
                .into(),
        header: vec![
            "group".into(),
            "votes".into(),
            "tie rate".into(),
            "agreement".into(),
            "reliability".into(),
        ],
        rows: rep
            .groups
            .iter()
            .enumerate()
            .map(|(i, g)| {
                vec![
                    Cell::Text(g.name.clone()),
                    Cell::Text(g.votes.to_string()),
                    Cell::Text(format!("{:.3}", g.tie_rate)),
                    g.agreement
                        .map_or(Cell::Empty, |a| Cell::Text(format!("{a:.3}"))),
                    rep.dawid_skene
                        .reliability
                        .get(i)
                        .map_or(Cell::Empty, |r| Cell::Text(format!("{r:.3}"))),
                ]
            })
            .collect(),
        decimals: 3,
    }];
    let mut inputs = vec![path.to_path_buf()];
    if path.is_dir() {
        inputs = std::fs::read_dir(path)
            .map(|d| {
                let mut v: Vec<PathBuf> = d.filter_map(|e| e.ok().map(|e| e.path())).collect();
                v.sort();
                v
            })
            .unwrap_or_default();
    }
    if let Some(d) = dataset {
        inputs.push(d.to_path_buf());
    }
    Ok(Report {
        title: format!(
            "Preferences: {}",
            path.file_name()
                .map_or("".into(), |n| n.to_string_lossy().into_owned())
        ),
        summary: format!(
            "{} pairs, {} segments, {} groups, {} rounds.",
            set.pairs.len(),
            set.segments.len(),
            set.groups.len(),
            set.rounds().len()
        ),
        figures,
        tables,
        inputs,
        seeds: vec![],
        config: None,
    })
}
