//! The report of an `uapa train` run directory.

use std::path::{Path, PathBuf};

use super::parts::{beta_pdfs, most_and_least_certain, read_text, reliability};
use crate::diagnostics::beta::BetaPosterior;
use crate::report::figure::{Figure, Plot, Series};
use crate::report::table::{Cell, Table};
use crate::report::{Report, ReportError};
use crate::run::follow::{read_metrics, read_round};
use crate::run::pipeline::{TrainConfig, TrainResult};

/// Issue 21's round instruments as text cells (no "best" to mark in bold).
fn instruments_table(method: &str, q: &[crate::align::quality::RoundQuality]) -> Table {
    let f = |x: Option<f64>, d: usize| x.map_or("–".into(), |v| format!("{v:.d$}"));
    let rows = q
        .iter()
        .enumerate()
        .map(|(r, q)| {
            vec![
                Cell::Text(r.to_string()),
                Cell::Text(f(q.flip_rate.map(|x| 100.0 * x), 1)),
                Cell::Text(f(q.prior_vs_next_share, 2)),
                Cell::Text(f(q.prior_vs_return, 2)),
                Cell::Text(match (q.prior_strength_mean, q.prior_strength_sd) {
                    (Some(m), Some(s)) => format!("{m:.1} ± {s:.1}"),
                    _ => "–".into(),
                }),
                Cell::Text(f(q.advantage_vs_return, 2)),
                Cell::Text(format!("{:.3}", q.abar_exact)),
                Cell::Text(f(q.abar_running, 3)),
                Cell::Text(match (q.bc_loss_policy, q.bc_loss_reference) {
                    (Some(p), Some(r)) => format!("{p:.4} vs {r:.4}"),
                    _ => "–".into(),
                }),
            ]
        })
        .collect();
    Table {
        name: "round_instruments".into(),
        caption: format!(
            "{method} round instruments: label flip rate against the true returns (%), Spearman ρ of the prior mean with the next round's vote shares and with the true returns, prior strength α+β (mean ± sd over segments), Spearman ρ of A(τ) with the true returns, exact Ā over the set vs the running estimate, drift: the evaluated policy's BC loss on held-out dataset windows vs the reference's"
        ),
        header: [
            "round",
            "flip %",
            "ρ prior, next votes",
            "ρ prior, return",
            "α+β",
            "ρ A, return",
            "Ā exact",
            "Ā running",
            "BC loss policy vs reference",
        ]
        .map(String::from)
        .to_vec(),
        rows,
        decimals: 2,
    }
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
    // Issue 21's instruments (measured on some steps only): which term drives the update.
    let norms: Vec<Series> = ["mle", "prior", "bc"]
        .iter()
        .filter_map(|k| {
            let p = term(&format!("grad_norm_{k}"));
            p.iter().any(|x| x.1 != 0.0).then(|| Series {
                name: (*k).into(),
                points: p,
                band: None,
            })
        })
        .collect();
    if !norms.is_empty() {
        figures.push(Figure {
            name: "gradient_norms".into(),
            title: format!(
                "{} gradient norm on θ of each weighted loss term",
                res.method
            ),
            x_label: "optimiser step (all rounds)".into(),
            y_label: "‖∇θ‖₂".into(),
            plot: Plot::Lines {
                series: norms,
                vlines: (1..nr).map(|r| (r * steps) as f64).collect(),
                diagonal: false,
            },
        });
    }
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
                    // The last round ran `final_episodes` when that is set.
                    n: if r + 1 == nr {
                        cfg.eval.final_count()
                    } else {
                        cfg.eval.episodes
                    },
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
    // `normalised` holds the paper's score: success rate in % for manipulation (Table 1).
    let (score, score_caption) = if res.success.is_empty() {
        ("normalised", "D4RL normalised score")
    } else {
        ("success %", "success rate in %")
    };
    let mut tables = vec![Table {
        name: "rounds".into(),
        caption: format!("{} per round: return (± std over episodes), {score_caption}, share of pairs whose margin contradicts the votes", res.method),
        header: vec!["round".into(), "return".into(), score.into(), "contradicting".into()],
        rows,
        decimals: 1,
    }];
    let quality = crate::run::follow::round_qualities(dir);
    if !quality.is_empty() {
        tables.push(instruments_table(&res.method, &quality));
    }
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
