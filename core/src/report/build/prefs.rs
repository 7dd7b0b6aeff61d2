//! The report of label files or a preference set.

use std::path::{Path, PathBuf};

use super::parts::{beta_pdfs, most_and_least_certain};
use crate::data::prefs::PreferenceSet;
use crate::report::figure::{Figure, Plot};
use crate::report::table::{Cell, Table};
use crate::report::{Report, ReportError};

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
