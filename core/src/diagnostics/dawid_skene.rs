//! Dawid–Skene reliability of annotator groups, by EM.
//!
//! Items are pairs, the latent class is the true answer (first / second / tie), annotators
//! are groups, and each group has a 3 × 3 confusion matrix. Procedure (fixed, so results are
//! reproducible): item posteriors start from the pooled vote shares; each iteration runs an
//! M-step (class priors = mean posteriors; confusion rows = 0.01 + Σ posterior · counts,
//! normalised) then an E-step; it stops when the log-likelihood gains less than
//! `tol · max(|ll|, 1)`, or after `max_iter` iterations. A group's reliability is Σ_k prior_k · confusion_kk, the
//! chance its vote matches the true class.

use serde::Serialize;

use super::pairs::ByPair;
use crate::data::prefs::PreferenceSet;

/// Additive smoothing of confusion counts (keeps every log finite).
pub const SMOOTHING: f64 = 0.01;

/// Result of the EM.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DawidSkene {
    /// Iterations run.
    pub iterations: usize,
    /// True when it stopped on the tolerance rather than the iteration cap.
    pub converged: bool,
    /// Final log-likelihood.
    pub log_likelihood: f64,
    /// Class priors (first, second, tie).
    pub prior: [f64; 3],
    /// Per group: `confusion[true][observed]`.
    pub confusion: Vec<[[f64; 3]; 3]>,
    /// Per group: Σ_k prior_k · confusion_kk.
    pub reliability: Vec<f64>,
    /// Per pair with votes: posterior over the true class (not in JSON summaries).
    #[serde(skip_serializing)]
    pub posterior: Vec<(u32, [f64; 3])>,
}

/// Runs Dawid–Skene on raw counts `counts[item][group] = [first, second, tie]`.
pub fn dawid_skene_counts(counts: &[Vec<[f64; 3]>], tol: f64, max_iter: usize) -> DawidSkene {
    let ni = counts.len();
    let ng = counts.first().map_or(0, |c| c.len());
    let mut t: Vec<[f64; 3]> = counts
        .iter()
        .map(|c| {
            let mut s = [0.0; 3];
            for g in c {
                for k in 0..3 {
                    s[k] += g[k];
                }
            }
            let z: f64 = s.iter().sum();
            [s[0] / z, s[1] / z, s[2] / z]
        })
        .collect();
    let mut last = f64::NEG_INFINITY;
    let (mut prior, mut conf, mut ll) = ([0.0; 3], vec![[[0.0; 3]; 3]; ng], 0.0);
    let mut it = 0;
    let mut converged = false;
    while it < max_iter {
        it += 1;
        for k in 0..3 {
            prior[k] = t.iter().map(|x| x[k]).sum::<f64>() / ni as f64;
        }
        // M-step, one sparse pass over the counts.
        for cg in conf.iter_mut() {
            *cg = [[SMOOTHING; 3]; 3];
        }
        for (i, ci) in counts.iter().enumerate() {
            for (g, cgi) in ci.iter().enumerate() {
                for (o, &n) in cgi.iter().enumerate() {
                    if n > 0.0 {
                        for tr in 0..3 {
                            conf[g][tr][o] += t[i][tr] * n;
                        }
                    }
                }
            }
        }
        for cg in conf.iter_mut() {
            for row in cg.iter_mut() {
                let z: f64 = row.iter().sum();
                row.iter_mut().for_each(|x| *x /= z);
            }
        }
        ll = 0.0;
        let log_conf: Vec<[[f64; 3]; 3]> =
            conf.iter().map(|c| c.map(|row| row.map(f64::ln))).collect();
        for i in 0..ni {
            let mut logs = [0.0; 3];
            for (tr, l) in logs.iter_mut().enumerate() {
                *l = if prior[tr] > 0.0 {
                    prior[tr].ln()
                } else {
                    f64::NEG_INFINITY
                };
                for g in 0..ng {
                    for o in 0..3 {
                        let n = counts[i][g][o];
                        if n > 0.0 {
                            *l += n * log_conf[g][tr][o];
                        }
                    }
                }
            }
            let mx = logs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let z: f64 = logs.iter().map(|l| (l - mx).exp()).sum();
            ll += mx + z.ln();
            for tr in 0..3 {
                t[i][tr] = (logs[tr] - mx).exp() / z;
            }
        }
        // Relative tolerance: the log-likelihood grows with the number of votes.
        if ll - last < tol * ll.abs().max(1.0) {
            converged = true;
            break;
        }
        last = ll;
    }
    let reliability = conf
        .iter()
        .map(|c| (0..3).map(|k| prior[k] * c[k][k]).sum())
        .collect();
    DawidSkene {
        iterations: it,
        converged,
        log_likelihood: ll,
        prior,
        confusion: conf,
        reliability,
        posterior: t
            .into_iter()
            .enumerate()
            .map(|(i, x)| (i as u32, x))
            .collect(),
    }
}

/// Dawid–Skene over a preference set (raw counts summed over rounds; pairs without votes
/// are left out). Posterior item ids are pair ids.
pub fn dawid_skene(set: &PreferenceSet, by: &ByPair, tol: f64, max_iter: usize) -> DawidSkene {
    let ng = set.groups.len();
    let mut ids = Vec::new();
    let mut counts = Vec::new();
    for p in 0..set.pairs.len() {
        let mut c = vec![[0.0f64; 3]; ng];
        let mut any = false;
        for v in by.votes(set, p) {
            let g = &mut c[v.group as usize];
            g[0] += v.first as f64;
            g[1] += v.second as f64;
            g[2] += v.tie as f64;
            any |= v.first + v.second + v.tie > 0;
        }
        if any {
            ids.push(p as u32);
            counts.push(c);
        }
    }
    let mut ds = dawid_skene_counts(&counts, tol, max_iter);
    for (k, id) in ids.into_iter().enumerate() {
        ds.posterior[k].0 = id;
    }
    ds
}
