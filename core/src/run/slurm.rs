//! Running an experiment's cells as a Slurm job array: uapa writes and submits the
//! `sbatch` script; Slurm schedules (nothing home-made schedules across machines). Each
//! array task runs one cell (`uapa experiment run-cell DIR --cell $SLURM_ARRAY_TASK_ID`),
//! which resumes a half-finished cell and skips a finished one.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Resources of every array task (`[slurm]` in an experiment config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmSettings {
    /// Partition (`--partition`); the cluster's default when absent.
    pub partition: Option<String>,
    /// Time limit per cell (`--time`).
    pub time: String,
    /// CPUs per cell (`--cpus-per-task`).
    pub cpus_per_task: u32,
    /// Memory per cell (`--mem`).
    pub mem: String,
    /// Extra `#SBATCH` options, verbatim (e.g. `--gres=gpu:1`, `--account=abc`).
    pub extra: Vec<String>,
}

impl Default for SlurmSettings {
    fn default() -> Self {
        SlurmSettings {
            partition: None,
            time: "02:00:00".into(),
            cpus_per_task: 1,
            mem: "2G".into(),
            extra: vec![],
        }
    }
}

/// Why Slurm could not take the job.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// Writing the script.
    #[error(transparent)]
    Read(#[from] crate::io::ReadError),
    /// `sbatch` missing or refusing.
    #[error("sbatch failed: {0}")]
    Sbatch(String),
}

/// Writes `<dir>/slurm/array.sbatch` for `cells` cells, each task running `exe`
/// (the uapa binary) on one cell; logs go to `<dir>/slurm/logs/<task>.out`.
pub fn write_script(
    dir: &Path,
    cells: usize,
    exe: &Path,
    s: &SlurmSettings,
) -> Result<PathBuf, SlurmError> {
    let sl = dir.join("slurm");
    let logs = sl.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| crate::io::ReadError::io(&logs, e))?;
    let dir = std::fs::canonicalize(dir).map_err(|e| crate::io::ReadError::io(dir, e))?;
    let logs = std::fs::canonicalize(&logs).map_err(|e| crate::io::ReadError::io(&logs, e))?;
    let mut t = String::from("#!/bin/bash\n");
    t.push_str("#SBATCH --job-name=uapa-experiment\n");
    t.push_str(&format!("#SBATCH --array=0-{}\n", cells.saturating_sub(1)));
    t.push_str(&format!("#SBATCH --output={}/%a.out\n", logs.display()));
    t.push_str(&format!("#SBATCH --time={}\n", s.time));
    t.push_str(&format!("#SBATCH --cpus-per-task={}\n", s.cpus_per_task));
    t.push_str(&format!("#SBATCH --mem={}\n", s.mem));
    if let Some(p) = &s.partition {
        t.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    for x in &s.extra {
        t.push_str(&format!("#SBATCH {x}\n"));
    }
    t.push_str("set -euo pipefail\n");
    t.push_str(&format!(
        "exec '{}' experiment run-cell '{}' --cell \"$SLURM_ARRAY_TASK_ID\"\n",
        exe.display(),
        dir.display()
    ));
    let p = sl.join("array.sbatch");
    crate::io::write_atomic(&p, t.as_bytes()).map_err(|e| crate::io::ReadError::io(&p, e))?;
    Ok(p)
}

/// Submits `script` with `sbatch --parsable`; returns the job id.
pub fn submit(script: &Path) -> Result<String, SlurmError> {
    let o = std::process::Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
        .map_err(|e| {
            SlurmError::Sbatch(format!(
                "cannot run sbatch ({e}); is Slurm installed and SLURM_CONF set?"
            ))
        })?;
    if !o.status.success() {
        return Err(SlurmError::Sbatch(
            String::from_utf8_lossy(&o.stderr).trim().to_string(),
        ));
    }
    let id = String::from_utf8_lossy(&o.stdout).trim().to_string();
    Ok(id.split(';').next().unwrap_or("").to_string())
}
