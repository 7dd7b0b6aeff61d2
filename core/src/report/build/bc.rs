//! The report of `uapa bc` learning curves: one run directory with a `curve.jsonl`, or a
//! folder of such runs (e.g. one per ε-net and seed), drawn together.

use std::path::{Path, PathBuf};

use crate::policy::curve::{read_curve, CurvePoint};
use crate::report::figure::{Figure, Plot, Series};
use crate::report::table::{Cell, Table};
use crate::report::{Report, ReportError};

/// Whether `path` is a BC run with a learning curve.
pub fn is_curve_run(path: &Path) -> bool {
    path.join("curve.jsonl").is_file()
}

/// The BC runs with curves directly under `path`, sorted by name (empty if none).
pub fn curve_runs_under(path: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(path)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| is_curve_run(p))
        .collect();
    v.sort();
    v
}

/// The score a point is drawn by: success in % for manipulation, else the paper's score
/// (D4RL normalised), with its 95 % half-width over the point's episodes.
fn score(p: &CurvePoint) -> (f64, f64) {
    let n = p.episodes.max(1) as f64;
    match p.success {
        Some(s) => (100.0 * s, 196.0 * (s * (1.0 - s) / n).sqrt()),
        None => {
            // normalised = a · return + b, so its spread is the returns' scaled alike.
            let a = if p.mean_return.abs() > 1e-12 {
                (p.normalised / p.mean_return).abs()
            } else {
                0.0
            };
            (p.normalised, 1.96 * a * p.std_return / n.sqrt())
        }
    }
}

/// The report of the curve runs `dirs` (one or more; the name of each is its folder's).
pub fn curves(dirs: &[PathBuf]) -> Result<Report, ReportError> {
    let runs: Vec<(String, Vec<CurvePoint>)> = dirs
        .iter()
        .map(|d| {
            let name = d
                .file_name()
                .map_or_else(|| d.display().to_string(), |n| n.to_string_lossy().into());
            (name, read_curve(&d.join("curve.jsonl"), usize::MAX))
        })
        .filter(|(_, pts)| !pts.is_empty())
        .collect();
    if runs.is_empty() {
        return Err(ReportError::Input(format!(
            "{}: no curve points yet (curve.jsonl is empty; `uapa bc --eval-every N` writes them)",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let manipulation = runs
        .iter()
        .all(|(_, p)| p.iter().all(|x| x.success.is_some()));
    let y_label = if manipulation {
        "success (%)"
    } else {
        "normalised score"
    };
    let series = |x: &dyn Fn(&CurvePoint) -> f64, y: &dyn Fn(&CurvePoint) -> (f64, f64)| {
        runs.iter()
            .map(|(name, pts)| Series {
                name: name.clone(),
                points: pts.iter().map(|p| (x(p), y(p).0)).collect(),
                band: Some(pts.iter().map(|p| y(p).1).collect()),
            })
            .collect::<Vec<_>>()
    };
    let lines = |series| Plot::Lines {
        series,
        vlines: Vec::new(),
        diagonal: false,
    };
    let episodes: Vec<usize> = runs
        .iter()
        .flat_map(|(_, p)| p.iter().map(|x| x.episodes))
        .collect();
    let (lo, hi) = (
        episodes.iter().min().copied().unwrap_or(0),
        episodes.iter().max().copied().unwrap_or(0),
    );
    let eps = if lo == hi {
        format!("{lo} episodes a point")
    } else {
        format!("{lo}–{hi} episodes a point")
    };
    let figures = vec![
        Figure {
            name: "curve_steps".into(),
            title: format!("Learning curve: {y_label} vs BC steps ({eps}, 95 % band)"),
            x_label: "BC steps".into(),
            y_label: y_label.into(),
            plot: lines(series(&|p| p.step as f64, &score)),
        },
        Figure {
            name: "curve_cpu".into(),
            title: format!("Learning curve: {y_label} vs training CPU time ({eps})"),
            x_label: "training CPU seconds (all threads)".into(),
            y_label: y_label.into(),
            plot: lines(series(&|p| p.train_cpu_s, &score)),
        },
        Figure {
            name: "curve_loss".into(),
            title: "Diffusion loss on the fixed windows vs BC steps".into(),
            x_label: "BC steps".into(),
            y_label: "loss".into(),
            plot: lines(
                series(&|p| p.step as f64, &|p| (p.loss, 0.0))
                    .into_iter()
                    .map(|s| Series { band: None, ..s })
                    .collect(),
            ),
        },
    ];
    let rows = runs
        .iter()
        .flat_map(|(name, pts)| {
            pts.iter().map(move |p| {
                let (s, half) = score(p);
                vec![
                    Cell::Text(name.clone()),
                    Cell::Text(p.step.to_string()),
                    Cell::Text(format!("{:.0}", p.train_cpu_s)),
                    Cell::Text(format!("{:.0}", p.train_wall_s)),
                    Cell::Text(p.episodes.to_string()),
                    Cell::Text(format!("{s:.1} ± {half:.1}")),
                    Cell::Text(if p.at_least.is_empty() {
                        "–".into()
                    } else {
                        p.at_least
                            .iter()
                            .map(|x| format!("{:.0}", 100.0 * x))
                            .collect::<Vec<_>>()
                            .join(" / ")
                    }),
                    Cell::Text(format!("{:.4} ({})", p.loss, p.loss_on)),
                ]
            })
        })
        .collect();
    let tables = vec![Table {
        name: "curve".into(),
        caption: format!("Learning-curve points: training CPU and wall seconds (evaluations excluded), {y_label} with its 95 % half-width over the point's episodes (normal approximation), sub-task shares p1–p4 (%) where the task has several, and the diffusion loss on the run's fixed windows"),
        header: [
            "run",
            "step",
            "CPU s",
            "wall s",
            "episodes",
            y_label,
            "p1 / … (%)",
            "loss",
        ]
        .map(String::from)
        .to_vec(),
        rows,
        decimals: 1,
    }];
    let mut inputs = Vec::new();
    for d in dirs {
        inputs.push(d.join("curve.jsonl"));
        inputs.push(d.join("config.toml"));
    }
    let config = (dirs.len() == 1)
        .then(|| std::fs::read_to_string(dirs[0].join("config.toml")).ok())
        .flatten();
    let seeds = dirs
        .iter()
        .filter_map(|d| std::fs::read_to_string(d.join("config.toml")).ok())
        .filter_map(|t| t.parse::<toml::Table>().ok())
        .filter_map(|t| t.get("bc")?.get("seed")?.as_integer())
        .map(|s| s as u64)
        .collect();
    Ok(Report {
        title: if runs.len() == 1 {
            format!("BC learning curve: {}", runs[0].0)
        } else {
            format!("BC learning curves: {} runs", runs.len())
        },
        summary: runs
            .iter()
            .map(|(name, pts)| {
                let last = pts.last().expect("non-empty");
                let (s, half) = score(last);
                format!(
                    "{name}: {y_label} {s:.1} ± {half:.1} at step {} after {:.0} CPU s of training",
                    last.step, last.train_cpu_s
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
            + ".",
        figures,
        tables,
        inputs,
        seeds,
        config,
    })
}
