//! Experiments: methods × noise settings × seeds of one [`TrainConfig`], each cell a run
//! directory, summarised as the paper's tables (mean ± std over seeds).
//!
//! Layout of an experiment folder:
//!
//! | path | content |
//! |---|---|
//! | `experiment.toml` | the resolved [`ExperimentConfig`] |
//! | `shared/` | data, labels and BC references shared by the cells |
//! | `cells/<method>-<noise>-s<seed>/` | one alignment run directory per cell |
//! | `results.parquet`, `results.csv`, `results.md` | one row per cell / the table |
//!
//! A cell whose `results.json` exists is finished and never recomputed.

use std::path::{Path, PathBuf};

use polars::prelude::*;
use serde::{Deserialize, Serialize};

use crate::align::method::Method;
use crate::pipeline::{train, PipelineError, Progress, TrainConfig, TrainResult};

/// An experiment grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Methods (names as in `align.method`).
    #[serde(default = "default_methods")]
    pub methods: Vec<String>,
    /// Seeds (the paper: 42, 43, 44).
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Label noise settings, one column group each (replacing `data.label.noise`); empty:
    /// the base config's labels only.
    #[serde(default)]
    pub noise: Vec<String>,
    /// The base configuration of every cell.
    #[serde(flatten)]
    pub base: TrainConfig,
}

fn default_methods() -> Vec<String> {
    vec!["diff-uapa".into(), "diff-cpl".into()]
}

fn default_seeds() -> Vec<u64> {
    vec![42, 43, 44]
}

/// One cell of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Method.
    pub method: Method,
    /// Noise setting (the label noise string), or `labels` for given label files.
    pub noise: String,
    /// Seed.
    pub seed: u64,
    /// The cell's full config.
    pub config: TrainConfig,
}

impl Cell {
    /// Its folder name under `cells/`.
    pub fn name(&self) -> String {
        let noise: String = self
            .noise
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        format!("{}-{}-s{}", self.method.name(), noise, self.seed)
    }
}

impl ExperimentConfig {
    /// The cells in a fixed order (method, noise, seed).
    pub fn cells(&self) -> Result<Vec<Cell>, PipelineError> {
        let noises: Vec<Option<String>> = if self.noise.is_empty() {
            vec![None]
        } else {
            self.noise.iter().cloned().map(Some).collect()
        };
        let mut out = Vec::new();
        for m in &self.methods {
            let method: Method = m.parse().map_err(PipelineError::Config)?;
            for n in &noises {
                for &seed in &self.seeds {
                    let mut c = self.base.clone();
                    c.align.method = method;
                    c.align.seed = seed;
                    let noise = match n {
                        Some(n) => {
                            c.data.label.noise = n.clone();
                            n.clone()
                        }
                        None if c.data.labels.is_empty() => c.data.label.noise.clone(),
                        None => "labels".into(),
                    };
                    out.push(Cell {
                        method,
                        noise,
                        seed,
                        config: c,
                    });
                }
            }
        }
        Ok(out)
    }
}

/// A finished cell's row of the results.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    /// The cell.
    pub cell: Cell,
    /// Its results.
    pub result: TrainResult,
}

/// Runs every unfinished cell of `cfg` in `dir`, in order; `progress` gets each cell's
/// progress, prefixed by a `Line` naming the cell.
pub fn run_experiment(
    cfg: &ExperimentConfig,
    dir: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Vec<CellResult>, PipelineError> {
    run_cells_in_order(cfg, dir, progress)
}

/// The number of cells to run at once by default: the machine's cores, and at most one per
/// GiB of available memory (a quick or demo cell stays well under that).
pub fn default_jobs() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mem_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map_or(cores, |kb| (kb / (1 << 20)).max(1) as usize);
    cores.min(mem_gib).max(1)
}

/// [`run_experiment`] with up to `jobs` cells at once (threads of this process; burn's CPU
/// kernels here use one core per cell). Shared inputs (data, labels, BC references) are
/// prepared first, one after another, so parallel cells only read them. Every cell is
/// deterministic, so the tables do not depend on `jobs`. Progress of parallel cells is
/// reported as lines prefixed by the cell's name.
pub fn run_experiment_jobs(
    cfg: &ExperimentConfig,
    dir: &Path,
    jobs: usize,
    progress: &mut (dyn FnMut(Progress<'_>) + Send),
) -> Result<Vec<CellResult>, PipelineError> {
    if jobs <= 1 {
        return run_cells_in_order(cfg, dir, progress);
    }
    std::fs::create_dir_all(dir).map_err(|e| crate::io::ReadError::io(dir, e))?;
    let p = dir.join("experiment.toml");
    let text = toml::to_string_pretty(cfg).map_err(|e| PipelineError::Config(e.to_string()))?;
    crate::io::write_atomic(&p, text.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    let cells = cfg.cells()?;
    let shared = dir.join("shared");
    let todo: Vec<usize> = (0..cells.len())
        .filter(|&i| read_result(&dir.join("cells").join(cells[i].name())).is_none())
        .collect();
    for (i, c) in cells.iter().enumerate().filter(|(i, _)| !todo.contains(i)) {
        progress(Progress::Line(format!(
            "cell {} ({}) already finished",
            i + 1,
            c.name()
        )));
    }
    for &i in &todo {
        crate::pipeline::prepare(&cells[i].config, &shared, progress)?;
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<Result<TrainResult, PipelineError>>>> = (0..todo.len())
        .map(|_| std::sync::Mutex::new(None))
        .collect();
    let progress = std::sync::Mutex::new(progress);
    std::thread::scope(|s| {
        for _ in 0..jobs.min(todo.len()) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&i) = todo.get(k) else { break };
                let cell = &cells[i];
                let name = cell.name();
                let say = |l: String| {
                    if let Ok(mut p) = progress.lock() {
                        (*p)(Progress::Line(l));
                    }
                };
                say(format!("cell {} ({name}) started", i + 1));
                let r = train(
                    &cell.config,
                    &dir.join("cells").join(&name),
                    &shared,
                    &mut |p| {
                        if let Progress::Line(l) = p {
                            say(format!("[{name}] {l}"));
                        }
                    },
                );
                say(format!(
                    "cell {} ({name}) {}",
                    i + 1,
                    if r.is_ok() { "finished" } else { "failed" }
                ));
                *slots[k].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
            });
        }
    });
    for slot in slots {
        if let Some(Err(e)) = slot.into_inner().unwrap_or_else(|e| e.into_inner()) {
            return Err(e);
        }
    }
    // Every cell is finished now: the in-order pass only reads results and writes tables.
    let mut quiet = |_: Progress<'_>| {};
    run_cells_in_order(cfg, dir, &mut quiet)
}

fn run_cells_in_order(
    cfg: &ExperimentConfig,
    dir: &Path,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<Vec<CellResult>, PipelineError> {
    std::fs::create_dir_all(dir).map_err(|e| crate::io::ReadError::io(dir, e))?;
    let p = dir.join("experiment.toml");
    let text = toml::to_string_pretty(cfg).map_err(|e| PipelineError::Config(e.to_string()))?;
    crate::io::write_atomic(&p, text.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    let cells = cfg.cells()?;
    let shared = dir.join("shared");
    let mut out = Vec::with_capacity(cells.len());
    for (i, cell) in cells.into_iter().enumerate() {
        let cdir = dir.join("cells").join(cell.name());
        let result = match read_result(&cdir) {
            Some(r) => {
                progress(Progress::Line(format!(
                    "cell {} ({}) already finished",
                    i + 1,
                    cell.name()
                )));
                r
            }
            None => {
                progress(Progress::Line(format!("cell {} ({})", i + 1, cell.name())));
                train(&cell.config, &cdir, &shared, progress)?
            }
        };
        out.push(CellResult { cell, result });
    }
    write_tables(dir, &out)?;
    Ok(out)
}

/// The results of a finished cell, if any.
pub fn read_result(dir: &Path) -> Option<TrainResult> {
    let b = std::fs::read(dir.join("results.json")).ok()?;
    serde_json::from_slice(&b).ok()
}

/// One row per cell: method, noise, seed, final return / std / normalised score, reference
/// return, contradicting share.
pub fn cell_frame(rows: &[CellResult]) -> PolarsResult<DataFrame> {
    let last = |v: &Vec<f64>| v.last().copied().unwrap_or(f64::NAN);
    df!(
        "method" => rows.iter().map(|r| r.cell.method.name()).collect::<Vec<_>>(),
        "noise" => rows.iter().map(|r| r.cell.noise.clone()).collect::<Vec<_>>(),
        "seed" => rows.iter().map(|r| r.cell.seed).collect::<Vec<_>>(),
        "return" => rows.iter().map(|r| last(&r.result.returns)).collect::<Vec<_>>(),
        "return_std" => rows.iter().map(|r| last(&r.result.return_std)).collect::<Vec<_>>(),
        "normalised" => rows.iter().map(|r| last(&r.result.normalised)).collect::<Vec<_>>(),
        "reference_return" => rows.iter().map(|r| r.result.reference_return.unwrap_or(f64::NAN)).collect::<Vec<_>>(),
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
    let mut methods: Vec<Method> = Vec::new();
    let mut noises: Vec<String> = Vec::new();
    for r in rows {
        if !methods.contains(&r.cell.method) {
            methods.push(r.cell.method);
        }
        if !noises.contains(&r.cell.noise) {
            noises.push(r.cell.noise.clone());
        }
    }
    let stat = |m: Method, n: &str| {
        let xs: Vec<f64> = rows
            .iter()
            .filter(|r| r.cell.method == m && r.cell.noise == n)
            .filter_map(|r| r.result.normalised.last().copied())
            .collect();
        let rs: Vec<f64> = rows
            .iter()
            .filter(|r| r.cell.method == m && r.cell.noise == n)
            .filter_map(|r| r.result.returns.last().copied())
            .collect();
        (!xs.is_empty()).then(|| (mean_std(&xs), mean_std(&rs).0, xs.len()))
    };
    let mut s = String::from("| method | BC reference return |");
    for n in &noises {
        s.push_str(&format!(" {n} |"));
    }
    s.push_str("\n|---|---|");
    s.push_str(&"---|".repeat(noises.len()));
    s.push('\n');
    for &m in &methods {
        let refs: Vec<f64> = rows
            .iter()
            .filter(|r| r.cell.method == m)
            .filter_map(|r| r.result.reference_return)
            .collect();
        let reference = if refs.is_empty() {
            "–".to_string()
        } else {
            let (a, b) = mean_std(&refs);
            format!("{a:.0} ± {b:.0}")
        };
        s.push_str(&format!("| {} | {reference} |", m.name()));
        for n in &noises {
            let best = methods
                .iter()
                .filter_map(|&o| stat(o, n).map(|x| x.0 .0))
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
    let md = format!(
        "# Results\n\nFinal D4RL normalised score after the last round, mean ± std over seeds \
         (mean return in parentheses, n = seeds); the BC reference's return before alignment \
         (diffusion or Gaussian-mixture policy, as the method uses) for comparison.\n\n{}",
        markdown_table(rows)
    );
    let p = dir.join("results.md");
    crate::io::write_atomic(&p, md.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    Ok(())
}
