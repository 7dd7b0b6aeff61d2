//! Reading a run directory while it is being written: new `metrics.jsonl` lines since the
//! last look, `status.json`, the per-round files and the inputs named in `config.toml`.
//!
//! The terminal UI's training screen and the reports read runs through this module, so a
//! half-written run (no `results.json` yet, a round still going) reads as far as it got.
//! Layouts are those of [`crate::run::dir`] (BC) and [`crate::run::pipeline`] (alignment).

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::io::{ReadError, ReadResult};
use crate::run::dir::{Metric, Status};

/// Reads `metrics.jsonl` incrementally: each [`MetricsTail::poll`] returns the whole lines
/// appended since the previous call.
#[derive(Debug, Default, Clone)]
pub struct MetricsTail {
    offset: u64,
    partial: String,
}

/// What one poll found.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Poll {
    /// The file was rewritten shorter (a resumed run drops lines after its checkpoint):
    /// throw away what was read before and keep `metrics`.
    pub reset: bool,
    /// New complete lines, in file order.
    pub metrics: Vec<Metric>,
}

impl MetricsTail {
    /// Starts at the beginning of the file.
    pub fn new() -> Self {
        Self::default()
    }

    /// New lines of `<dir>/metrics.jsonl`. A missing file is an empty poll (the run has
    /// not logged yet); a line that is not a metric is skipped.
    pub fn poll(&mut self, dir: &Path) -> ReadResult<Poll> {
        let p = dir.join("metrics.jsonl");
        let mut f = match std::fs::File::open(&p) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Poll::default()),
            Err(e) => return Err(ReadError::io(&p, e)),
        };
        let len = f.metadata().map_err(|e| ReadError::io(&p, e))?.len();
        let mut reset = false;
        if len < self.offset {
            // Rewritten by `truncate_metrics` (atomic replace): start over.
            self.offset = 0;
            self.partial.clear();
            reset = true;
        }
        f.seek(SeekFrom::Start(self.offset))
            .map_err(|e| ReadError::io(&p, e))?;
        let mut buf = Vec::new();
        f.read_to_end(&mut buf).map_err(|e| ReadError::io(&p, e))?;
        self.offset += buf.len() as u64;
        self.partial.push_str(&String::from_utf8_lossy(&buf));
        let mut metrics = Vec::new();
        // Keep a trailing line without its newline for the next poll.
        let complete = match self.partial.rfind('\n') {
            Some(i) => {
                let rest = self.partial.split_off(i + 1);
                std::mem::replace(&mut self.partial, rest)
            }
            None => String::new(),
        };
        for line in complete.lines() {
            if let Ok(m) = serde_json::from_str::<Metric>(line) {
                metrics.push(m);
            }
        }
        Ok(Poll { reset, metrics })
    }
}

/// Every metric of a run (lines that do not parse are skipped).
pub fn read_metrics(dir: &Path) -> Vec<Metric> {
    MetricsTail::new()
        .poll(dir)
        .map(|p| p.metrics)
        .unwrap_or_default()
}

/// `status.json`, if the run has written one.
pub fn read_status(dir: &Path) -> Option<Status> {
    let b = std::fs::read(dir.join("status.json")).ok()?;
    serde_json::from_slice(&b).ok()
}

/// One segment row of `rounds/r<k>/segments.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundSegment {
    /// Segment id in the run's preference set.
    pub segment: u32,
    /// Beta prior α.
    pub alpha: f64,
    /// Beta prior β.
    pub beta: f64,
    /// Implicit advantage A(τ) under the aligned policy.
    pub advantage: f64,
}

/// One pair row of `rounds/r<k>/pairs.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundPair {
    /// Pair id in the run's preference set.
    pub pair: u32,
    /// Segment shown first.
    pub first: u32,
    /// Segment shown second.
    pub second: u32,
    /// Training target (share of votes for the first segment).
    pub y: f64,
    /// Regret margin A(first) − A(second).
    pub margin: f64,
    /// The margin's sign contradicts the votes.
    pub contradicts: bool,
}

/// The per-round files of an alignment run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RoundFiles {
    /// `segments.csv`.
    pub segments: Vec<RoundSegment>,
    /// `pairs.csv`.
    pub pairs: Vec<RoundPair>,
}

/// `rounds/r<round>/{segments,pairs}.csv`, if both exist (rows that do not parse skipped).
pub fn read_round(dir: &Path, round: usize) -> Option<RoundFiles> {
    let d = dir.join(format!("rounds/r{round}"));
    let rows = |name: &str| -> Option<Vec<Vec<String>>> {
        let t = std::fs::read_to_string(d.join(name)).ok()?;
        Some(
            t.lines()
                .skip(1)
                .map(|l| l.split(',').map(str::to_owned).collect())
                .collect(),
        )
    };
    let segments = rows("segments.csv")?
        .iter()
        .filter_map(|f| {
            Some(RoundSegment {
                segment: f.first()?.parse().ok()?,
                alpha: f.get(3)?.parse().ok()?,
                beta: f.get(4)?.parse().ok()?,
                advantage: f.get(5)?.parse().ok()?,
            })
        })
        .collect();
    let pairs = rows("pairs.csv")?
        .iter()
        .filter_map(|f| {
            Some(RoundPair {
                pair: f.first()?.parse().ok()?,
                first: f.get(1)?.parse().ok()?,
                second: f.get(2)?.parse().ok()?,
                y: f.get(3)?.parse().ok()?,
                margin: f.get(4)?.parse().ok()?,
                contradicts: f.get(5)? == "true",
            })
        })
        .collect();
    Some(RoundFiles { segments, pairs })
}

/// Evaluation after one round (`rounds/r<k>/eval.json`) or of a BC run (`eval.json`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct EvalSummary {
    /// Mean episode return.
    pub mean: f64,
    /// Its standard deviation over episodes.
    pub std: f64,
    /// D4RL-normalised score, when the env has reference scores.
    #[serde(default)]
    pub normalised: Option<f64>,
    /// Success rate in [0, 1] (manipulation tasks).
    #[serde(default)]
    pub success: Option<f64>,
}

impl EvalSummary {
    /// The score a results table shows: the success rate in % for a manipulation task (as
    /// the paper's Table 1), else the D4RL-normalised score.
    pub fn score(&self) -> Option<f64> {
        self.success.map(|s| 100.0 * s).or(self.normalised)
    }
}

/// The heading of [`EvalSummary::score`] for a run's evaluations.
pub fn score_heading(evals: &[EvalSummary]) -> &'static str {
    if evals.iter().any(|e| e.success.is_some()) {
        "success %"
    } else {
        "normalised"
    }
}

/// Evaluations of rounds 0, 1, … as far as they exist (stops at the first missing round).
pub fn round_evals(dir: &Path) -> Vec<EvalSummary> {
    (0..)
        .map_while(|r| {
            let b = std::fs::read(dir.join(format!("rounds/r{r}/eval.json"))).ok()?;
            serde_json::from_slice(&b).ok()
        })
        .collect()
}

/// Round instruments of rounds 0, 1, … (`rounds/r<k>/quality.json`) as far as they exist.
pub fn round_qualities(dir: &Path) -> Vec<crate::align::quality::RoundQuality> {
    (0..)
        .map_while(|r| {
            let b = std::fs::read(dir.join(format!("rounds/r{r}/quality.json"))).ok()?;
            serde_json::from_slice(&b).ok()
        })
        .collect()
}

/// What `config.toml` says about a run: its inputs and planned size.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunInputs {
    /// Dataset file (`[run] dataset`).
    pub dataset: Option<PathBuf>,
    /// Label files / preference sets (`[run] labels`).
    pub labels: Vec<PathBuf>,
    /// Alignment method (`[align] method`); `None` for a BC run.
    pub method: Option<String>,
    /// Planned rounds (`rounds`).
    pub rounds: Option<usize>,
    /// Steps per round (`[align] steps`), or BC steps.
    pub steps_per_round: Option<usize>,
    /// Evaluation of the BC reference policy (`reference_return` in `results.json`), when
    /// the run got that far.
    pub reference_return: Option<f64>,
}

impl RunInputs {
    /// Reads `<dir>/config.toml` (and `results.json` when present).
    pub fn read(dir: &Path) -> ReadResult<Self> {
        let p = dir.join("config.toml");
        let text = std::fs::read_to_string(&p).map_err(|e| ReadError::io(&p, e))?;
        let t: toml::Table = toml::from_str(&text).map_err(|e| ReadError::Value {
            path: p.clone(),
            key: "/".into(),
            detail: e.to_string(),
            hint: "config.toml of a run is written by `uapa train` / `uapa bc`".into(),
        })?;
        let run = t.get("run").and_then(|r| r.as_table());
        let dataset = run
            .and_then(|r| r.get("dataset")?.as_str())
            .map(PathBuf::from);
        let labels = run
            .and_then(|r| r.get("labels")?.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_array()?.first()?.as_str().map(PathBuf::from))
                    .collect()
            })
            .unwrap_or_default();
        let align = t.get("align").and_then(|a| a.as_table());
        let method = align
            .and_then(|a| a.get("method")?.as_str())
            .map(str::to_owned);
        let int = |v: Option<&toml::Value>| v.and_then(|x| x.as_integer()).map(|x| x as usize);
        let rounds = int(t.get("rounds"));
        let steps_per_round = int(align.and_then(|a| a.get("steps")))
            .or_else(|| int(t.get("bc").and_then(|b| b.get("steps"))));
        let reference_return = std::fs::read(dir.join("results.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| v.get("reference_return")?.as_f64());
        Ok(RunInputs {
            dataset,
            labels,
            method,
            rounds,
            steps_per_round,
            reference_return,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::dir::RunDir;
    use std::io::Write;

    fn metric(step: usize) -> Metric {
        Metric {
            step,
            round: step / 10,
            loss: 1.0 / (step as f64 + 1.0),
            lr: 1e-4,
            steps_per_s: 5.0,
            terms: [("mle".to_string(), 0.5)].into_iter().collect(),
        }
    }

    #[test]
    fn manipulation_evaluations_show_success_rates() {
        let loco: EvalSummary =
            serde_json::from_str(r#"{"mean": 300, "std": 2, "normalised": 41.5}"#).unwrap();
        let manip: EvalSummary = serde_json::from_str(
            r#"{"mean": 1.5, "std": 0.5, "normalised": 35.0, "success": 0.35}"#,
        )
        .unwrap();
        assert_eq!(
            (loco.score(), score_heading(&[loco])),
            (Some(41.5), "normalised")
        );
        assert_eq!(score_heading(&[loco, manip]), "success %");
        assert!((manip.score().unwrap() - 35.0).abs() < 1e-12);
    }

    #[test]
    fn tail_returns_only_new_whole_lines_and_resets_on_rewrite() {
        let d = tempfile::tempdir().unwrap();
        let run = RunDir::create(d.path()).unwrap();
        let mut tail = MetricsTail::new();
        assert_eq!(tail.poll(d.path()).unwrap(), Poll::default());
        for s in 0..3 {
            run.append_metric(&metric(s)).unwrap();
        }
        let p = tail.poll(d.path()).unwrap();
        assert_eq!(
            p.metrics.iter().map(|m| m.step).collect::<Vec<_>>(),
            [0, 1, 2]
        );
        assert!(!p.reset);
        // Half a line is held back until its newline arrives.
        let path = d.path().join("metrics.jsonl");
        let line = serde_json::to_string(&metric(3)).unwrap();
        let (head, rest) = line.split_at(10);
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(head.as_bytes()).unwrap();
        assert!(tail.poll(d.path()).unwrap().metrics.is_empty());
        f.write_all(format!("{rest}\n").as_bytes()).unwrap();
        assert_eq!(tail.poll(d.path()).unwrap().metrics, vec![metric(3)]);
        // A resumed run truncates the file: the next poll starts over.
        run.truncate_metrics(2).unwrap();
        let p = tail.poll(d.path()).unwrap();
        assert!(p.reset);
        assert_eq!(p.metrics.iter().map(|m| m.step).collect::<Vec<_>>(), [0, 1]);
    }

    #[test]
    fn rounds_and_inputs_read_back() {
        let d = tempfile::tempdir().unwrap();
        let r0 = d.path().join("rounds/r0");
        std::fs::create_dir_all(&r0).unwrap();
        std::fs::write(
            r0.join("segments.csv"),
            "segment,start,len,alpha,beta,advantage\n0,10,64,2.5,1.5,0.25\n1,90,64,1,3,-0.5\n",
        )
        .unwrap();
        std::fs::write(
            r0.join("pairs.csv"),
            "pair,first,second,y,margin,contradicts\n0,0,1,1,0.75,false\nbad line\n",
        )
        .unwrap();
        std::fs::write(
            r0.join("eval.json"),
            r#"{"returns":[1,2],"mean":1.5,"std":0.5,"normalised":3.0}"#,
        )
        .unwrap();
        let rf = read_round(d.path(), 0).unwrap();
        assert_eq!(rf.segments.len(), 2);
        assert_eq!(rf.segments[1].advantage, -0.5);
        assert_eq!(
            rf.pairs,
            vec![RoundPair {
                pair: 0,
                first: 0,
                second: 1,
                y: 1.0,
                margin: 0.75,
                contradicts: false
            }]
        );
        assert!(read_round(d.path(), 1).is_none());
        assert_eq!(round_evals(d.path()).len(), 1);
        assert_eq!(round_evals(d.path())[0].normalised, Some(3.0));
        std::fs::write(
            d.path().join("config.toml"),
            "rounds = 4\n[run]\nversion = 1\ndataset = \"d.hdf5\"\nlabels = [[\"l.json\", \"ab\"]]\n[align]\nmethod = \"diff-uapa\"\nsteps = 100\n",
        )
        .unwrap();
        let ri = RunInputs::read(d.path()).unwrap();
        assert_eq!(ri.dataset, Some(PathBuf::from("d.hdf5")));
        assert_eq!(ri.labels, vec![PathBuf::from("l.json")]);
        assert_eq!(ri.method.as_deref(), Some("diff-uapa"));
        assert_eq!((ri.rounds, ri.steps_per_round), (Some(4), Some(100)));
        assert!(RunInputs::read(&d.path().join("nope")).is_err());
    }
}
