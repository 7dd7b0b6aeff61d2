//! The tables a study needs beside an experiment's results: the paired differences with
//! their 95 % intervals, and the last round's instruments of every arm (issue 21), so a
//! reading can say which instrument shows why an arm wins or loses.

use std::path::{Path, PathBuf};

use crate::report::figure::{Figure, Plot};
use crate::report::table::{Cell, Table};
use crate::run::cells::{Cell as GridCell, CellResult};
use crate::run::follow::round_qualities;
use crate::run::pipeline::TrainResult;
use crate::run::tables::{difference_units, differences, mean_std, Difference};

/// The finished cells as the tables' rows.
fn as_rows(done: &[(GridCell, TrainResult, PathBuf)]) -> Vec<CellResult> {
    done.iter()
        .map(|(c, r, _)| CellResult {
            cell: c.clone(),
            result: r.clone(),
        })
        .collect()
}

/// The differences of [`differences`] as two tables (`differences_reference`,
/// `differences_cpl`); text cells, since no column has a "best".
pub fn difference_tables(done: &[(GridCell, TrainResult, PathBuf)]) -> Vec<Table> {
    let rows = as_rows(done);
    let units = difference_units(&rows);
    let (vs_reference, vs_cpl) = differences(&rows);
    let table = |name: &str, caption: String, ds: &[Difference]| Table {
        name: name.into(),
        caption,
        header: ["difference", "noise", "mean", "95 % interval", "seeds"]
            .map(String::from)
            .to_vec(),
        rows: ds
            .iter()
            .map(|d| {
                let (mean, ci) = d.cells();
                vec![
                    Cell::Text(d.label.clone()),
                    Cell::Text(d.noise.clone()),
                    Cell::Text(mean),
                    Cell::Text(ci),
                    Cell::Text(d.values.len().to_string()),
                ]
            })
            .collect(),
        decimals: 1,
    };
    let mut out = vec![table(
        "differences_reference",
        format!("Final score minus the cell's own BC reference ({units}), paired by seed: mean and 95 % Student-t interval"),
        &vs_reference,
    )];
    if !vs_cpl.is_empty() {
        out.push(table(
            "differences_cpl",
            format!("Diff-UAPA minus Diff-CPL ({units}), paired by seed: mean and 95 % Student-t interval; variants only Diff-UAPA runs are compared with Diff-CPL of the grid's first variant"),
            &vs_cpl,
        ));
    }
    out
}

/// Diff-UAPA − Diff-CPL per variant as bars whose whiskers are the 95 % interval (half its
/// width as the "± std" slot), one bar group per variant; `None` without such pairs.
pub fn difference_figure(done: &[(GridCell, TrainResult, PathBuf)]) -> Option<Figure> {
    let rows = as_rows(done);
    let (_, vs_cpl) = differences(&rows);
    let shown: Vec<&Difference> = vs_cpl.iter().filter(|d| d.ci.is_some()).collect();
    if shown.is_empty() {
        return None;
    }
    // "diff-uapa/w0.25 − diff-cpl/paper" → "w0.25"; without variants the method pair.
    let name = |d: &Difference| {
        d.label
            .split(" − ")
            .next()
            .and_then(|a| a.split_once('/').map(|x| x.1.to_string()))
            .unwrap_or_else(|| d.label.clone())
    };
    Some(Figure {
        name: "differences_cpl".into(),
        title: "Diff-UAPA − Diff-CPL, paired by seed (whiskers: 95 % interval)".into(),
        x_label: "variant".into(),
        y_label: format!("difference ({})", difference_units(&rows)),
        plot: Plot::Bars {
            categories: shown.iter().map(|d| name(d)).collect(),
            series: vec![(
                "Diff-UAPA − Diff-CPL".into(),
                shown
                    .iter()
                    .map(|d| {
                        let (m, lo, hi) = d.ci.expect("filtered");
                        (m, (hi - lo) / 2.0)
                    })
                    .collect(),
            )],
        },
    })
}

/// Each arm's last-round instruments (`rounds/r<k>/quality.json`), mean ± std over its
/// seeds; `None` when no cell has any.
pub fn instruments_table(done: &[(GridCell, TrainResult, PathBuf)]) -> Option<Table> {
    let mut arms: Vec<(String, String)> = Vec::new();
    for (c, _, _) in done {
        let k = (c.arm(), c.noise.clone());
        if !arms.contains(&k) {
            arms.push(k);
        }
    }
    let last = |d: &Path| round_qualities(d).last().copied();
    type Pick = fn(&crate::align::quality::RoundQuality) -> Option<f64>;
    let columns: [(&str, Pick, f64); 5] = [
        ("flip %", |q| q.flip_rate, 100.0),
        ("ρ prior, return", |q| q.prior_vs_return, 1.0),
        ("α+β", |q| q.prior_strength_mean, 1.0),
        ("ρ A, return", |q| q.advantage_vs_return, 1.0),
        (
            "drift (BC loss − reference's)",
            |q| Some(q.bc_loss_policy? - q.bc_loss_reference?),
            1.0,
        ),
    ];
    let mut any = false;
    let rows = arms
        .iter()
        .map(|(arm, noise)| {
            let qs: Vec<_> = done
                .iter()
                .filter(|(c, _, _)| &c.arm() == arm && &c.noise == noise)
                .filter_map(|(_, _, d)| last(d))
                .collect();
            any |= !qs.is_empty();
            let mut row = vec![Cell::Text(arm.clone()), Cell::Text(noise.clone())];
            row.extend(columns.iter().map(|(name, pick, scale)| {
                let xs: Vec<f64> = qs
                    .iter()
                    .filter_map(|q| pick(q).map(|x| x * scale))
                    .filter(|x| x.is_finite())
                    .collect();
                if xs.is_empty() {
                    return Cell::Text("–".into());
                }
                let (m, s) = mean_std(&xs);
                let d = if name.starts_with("drift") { 4 } else { 2 };
                Cell::Text(format!("{m:.d$} ± {s:.d$}"))
            }));
            row
        })
        .collect();
    let mut header = vec!["arm".to_string(), "noise".to_string()];
    header.extend(columns.iter().map(|c| c.0.to_string()));
    any.then(|| Table {
        name: "instruments".into(),
        caption: "Last round's instruments per arm, mean ± std over seeds: label flip rate against the true returns, Spearman ρ of the prior mean and of A(τ) with the true returns, prior strength α+β, and drift (the evaluated policy's BC loss on held-out dataset windows minus the reference's)".into(),
        header,
        rows,
        decimals: 2,
    })
}
