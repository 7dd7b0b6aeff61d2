//! The tables of an experiment: one row per finished cell (Parquet, CSV) and the paper's
//! shape (Markdown): one row per arm (method, or method/variant), one column per noise
//! setting, mean ± std over seeds.
//!
//! May import: [`super::cells`] and the pipeline's results.

use std::path::{Path, PathBuf};

use polars::prelude::*;

use super::cells::CellResult;
use crate::run::pipeline::PipelineError;

/// One row per cell: method, variant (empty without variants), noise, seed, final return / std / normalised score (success %
/// for manipulation), reference return, contradicting share, and the success shares of the
/// final policy and of the reference (NaN for locomotion).
pub fn cell_frame(rows: &[CellResult]) -> PolarsResult<DataFrame> {
    let last = |v: &Vec<f64>| v.last().copied().unwrap_or(f64::NAN);
    df!(
        "method" => rows.iter().map(|r| r.cell.method.name()).collect::<Vec<_>>(),
        "variant" => rows.iter().map(|r| r.cell.variant.clone().unwrap_or_default()).collect::<Vec<_>>(),
        "noise" => rows.iter().map(|r| r.cell.noise.clone()).collect::<Vec<_>>(),
        "seed" => rows.iter().map(|r| r.cell.seed).collect::<Vec<_>>(),
        "return" => rows.iter().map(|r| last(&r.result.returns)).collect::<Vec<_>>(),
        "return_std" => rows.iter().map(|r| last(&r.result.return_std)).collect::<Vec<_>>(),
        "normalised" => rows.iter().map(|r| last(&r.result.normalised)).collect::<Vec<_>>(),
        "reference_return" => rows.iter().map(|r| r.result.reference_return.unwrap_or(f64::NAN)).collect::<Vec<_>>(),
        "success" => rows.iter().map(|r| last(&r.result.success)).collect::<Vec<_>>(),
        "reference_success" => rows.iter().map(|r| r.result.reference_success.unwrap_or(f64::NAN)).collect::<Vec<_>>(),
        "contradicting" => rows.iter().map(|r| last(&r.result.contradicting)).collect::<Vec<_>>(),
    )
}

/// Mean and sample standard deviation.
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = if x.len() > 1 {
        x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, v.sqrt())
}

/// The table of the paper's shape: one row per method, one column per noise setting,
/// "mean ± std" of the final normalised score over seeds (returns in parentheses); the best
/// mean per column in bold.
pub fn markdown_table(rows: &[CellResult]) -> String {
    let mut methods: Vec<String> = Vec::new();
    let mut noises: Vec<String> = Vec::new();
    for r in rows {
        if !methods.contains(&r.cell.arm()) {
            methods.push(r.cell.arm());
        }
        if !noises.contains(&r.cell.noise) {
            noises.push(r.cell.noise.clone());
        }
    }
    let stat = |m: &str, n: &str| {
        let xs: Vec<f64> = rows
            .iter()
            .filter(|r| r.cell.arm() == m && r.cell.noise == n)
            .filter_map(|r| r.result.normalised.last().copied())
            .collect();
        let rs: Vec<f64> = rows
            .iter()
            .filter(|r| r.cell.arm() == m && r.cell.noise == n)
            .filter_map(|r| r.result.returns.last().copied())
            .collect();
        (!xs.is_empty()).then(|| (mean_std(&xs), mean_std(&rs).0, xs.len()))
    };
    // Manipulation cells report success rates (Table 1), locomotion normalised scores.
    let success = rows.iter().any(|r| !r.result.success.is_empty());
    let mut s = String::from(if success {
        "| method | BC reference success % |"
    } else {
        "| method | BC reference return |"
    });
    for n in &noises {
        s.push_str(&format!(" {n} |"));
    }
    s.push_str("\n|---|---|");
    s.push_str(&"---|".repeat(noises.len()));
    s.push('\n');
    for m in &methods {
        let refs: Vec<f64> = rows
            .iter()
            .filter(|r| &r.cell.arm() == m)
            .filter_map(|r| {
                if success {
                    r.result.reference_success.map(|x| 100.0 * x)
                } else {
                    r.result.reference_return
                }
            })
            .collect();
        let reference = if refs.is_empty() {
            "–".to_string()
        } else {
            let (a, b) = mean_std(&refs);
            format!("{a:.0} ± {b:.0}")
        };
        s.push_str(&format!("| {m} | {reference} |"));
        for n in &noises {
            let best = methods
                .iter()
                .filter_map(|o| stat(o, n).map(|x| x.0 .0))
                .fold(f64::NEG_INFINITY, f64::max);
            match stat(m, n) {
                Some(((mean, sd), ret, k)) => {
                    let cell = format!("{mean:.1} ± {sd:.1} ({ret:.0}, n={k})");
                    if mean == best && methods.len() > 1 {
                        s.push_str(&format!(" **{cell}** |"));
                    } else {
                        s.push_str(&format!(" {cell} |"));
                    }
                }
                None => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    s
}

/// Writes `results.parquet`, `results.csv` and `results.md`, each atomically.
pub fn write_tables(dir: &Path, rows: &[CellResult]) -> Result<(), PipelineError> {
    let mut df = cell_frame(rows).map_err(|e| PipelineError::Config(e.to_string()))?;
    let write = |name: &str,
                 f: &mut dyn FnMut(&mut Vec<u8>) -> PolarsResult<()>|
     -> Result<PathBuf, PipelineError> {
        let mut buf = Vec::new();
        f(&mut buf).map_err(|e| PipelineError::Config(e.to_string()))?;
        let p = dir.join(name);
        crate::io::write_atomic(&p, &buf).map_err(|e| crate::io::ReadError::io(&p, e))?;
        Ok(p)
    };
    write("results.parquet", &mut |b| {
        ParquetWriter::new(b).finish(&mut df).map(|_| ())
    })?;
    write("results.csv", &mut |b| CsvWriter::new(b).finish(&mut df))?;
    let what = if rows.iter().any(|r| !r.result.success.is_empty()) {
        "Final success rate in % after the last round, mean ± std over seeds (mean return in \
         parentheses, n = seeds); the BC reference's success rate before alignment"
    } else {
        "Final D4RL normalised score after the last round, mean ± std over seeds (mean return \
         in parentheses, n = seeds); the BC reference's return before alignment"
    };
    let md = format!(
        "# Results\n\n{what} (diffusion or Gaussian-mixture policy, as the method uses) for \
         comparison.\n\n{}",
        markdown_table(rows)
    );
    let p = dir.join("results.md");
    crate::io::write_atomic(&p, md.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::method::Method;
    use crate::run::cells::Cell;
    use crate::run::pipeline::{TrainConfig, TrainResult};

    fn row(method: Method, seed: u64, success: &[f64], reference: f64) -> CellResult {
        let config: TrainConfig = toml::from_str("[data]\nenv = \"lift\"").expect("config");
        CellResult {
            cell: Cell {
                method,
                variant: None,
                noise: "reversal:0.2:0.5".into(),
                seed,
                config,
            },
            result: TrainResult {
                method: method.name().into(),
                seed,
                env: "lift".into(),
                returns: vec![50.0; success.len()],
                return_std: vec![1.0; success.len()],
                normalised: success.iter().map(|s| 100.0 * s).collect(),
                reference_return: Some(40.0),
                success: success.to_vec(),
                reference_success: Some(reference),
                contradicting: vec![0.1; success.len()],
            },
        }
    }

    #[test]
    fn manipulation_tables_show_success_rates_over_seeds() {
        let rows = vec![
            row(Method::DiffUapa, 42, &[0.4, 0.6], 0.4),
            row(Method::DiffUapa, 43, &[0.5, 0.8], 0.3),
            row(Method::DiffCpl, 42, &[0.4, 0.5], 0.4),
        ];
        let t = markdown_table(&rows);
        assert!(t.contains("BC reference success %"), "{t}");
        // Final success 60 % and 80 %: mean 70, sample std 14.14; reference 35 ± 7.
        assert!(
            t.contains("| diff-uapa | 35 ± 7 | **70.0 ± 14.1 (50, n=2)** |"),
            "{t}"
        );
        assert!(
            t.contains("| diff-cpl | 40 ± 0 | 50.0 ± 0.0 (50, n=1) |"),
            "{t}"
        );
        let df = cell_frame(&rows).unwrap();
        let s: Vec<f64> = df
            .column("success")
            .unwrap()
            .f64()
            .unwrap()
            .into_no_null_iter()
            .collect();
        assert_eq!(s, [0.6, 0.8, 0.5]);
    }
}
