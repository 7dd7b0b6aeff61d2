//! The segments of a preference set as policy windows: each segment of L steps is cut into
//! windows at positions 0, stride, 2·stride, … < L, each with the chunk/condition layout of
//! BC (see [`super::windows`]), clamped to the segment. Segments are padded to the longest
//! segment's window count; padded windows are marked invalid and get weight 0.

use super::windows::Normalizer;
use crate::data::prefs::PreferenceSet;
use crate::data::store::TrajectoryStore;

/// Windows of every segment of a set, normalised.
#[derive(Debug, Clone, Default)]
pub struct SegmentWindows {
    /// Segments S.
    pub segments: usize,
    /// Windows per segment W (padded).
    pub windows: usize,
    /// Chunk length H.
    pub horizon: usize,
    /// Observation steps To.
    pub obs_steps: usize,
    /// Observation width O.
    pub obs_dim: usize,
    /// Action width A.
    pub act_dim: usize,
    /// Conditions, `S · W · To · O`.
    pub obs: Vec<f32>,
    /// Chunks, `S · W · H · A`.
    pub act: Vec<f32>,
    /// Position of each window in its segment (steps), `S · W`.
    pub pos: Vec<u32>,
    /// Whether a window exists (false for padding), `S · W`.
    pub valid: Vec<bool>,
    /// Per-step features of each segment for the prior model: normalised observation then
    /// action, `S · Lmax · (O + A)`, zero-padded.
    pub steps: Vec<f32>,
    /// Length of each segment.
    pub lens: Vec<usize>,
    /// Longest segment Lmax.
    pub max_len: usize,
}

/// Raw store rows of every segment (following the set's index space), or the first
/// segment that does not fit in the store.
pub fn segment_rows(set: &PreferenceSet, store: &TrajectoryStore) -> Result<Vec<Vec<usize>>, u32> {
    let q = crate::diagnostics::posteriors::index_rows(set, store);
    set.segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (a, b) = (s.start as usize, s.start as usize + s.len as usize);
            match &q {
                Some(q) => q.get(a..b).map(|r| r.to_vec()),
                None => (b <= store.len()).then(|| (a..b).collect()),
            }
            .filter(|r| !r.is_empty())
            .ok_or(i as u32)
        })
        .collect()
}

impl SegmentWindows {
    /// Cuts every segment of `set` into windows.
    pub fn build(
        set: &PreferenceSet,
        store: &TrajectoryStore,
        obs_norm: &Normalizer,
        act_norm: &Normalizer,
        horizon: usize,
        obs_steps: usize,
        stride: usize,
    ) -> Result<Self, u32> {
        let rows = segment_rows(set, store)?;
        let (od, ad) = (store.obs_dim(), store.act_dim());
        let stride = stride.max(1);
        let max_len = rows.iter().map(Vec::len).max().unwrap_or(0);
        let windows = max_len.div_ceil(stride);
        let s = rows.len();
        let mut w = SegmentWindows {
            segments: s,
            windows,
            horizon,
            obs_steps,
            obs_dim: od,
            act_dim: ad,
            obs: Vec::with_capacity(s * windows * obs_steps * od),
            act: Vec::with_capacity(s * windows * horizon * ad),
            pos: Vec::with_capacity(s * windows),
            valid: Vec::with_capacity(s * windows),
            steps: Vec::with_capacity(s * max_len * (od + ad)),
            lens: rows.iter().map(Vec::len).collect(),
            max_len,
        };
        for r in &rows {
            let l = r.len() as isize;
            for k in 0..windows {
                let p = (k * stride) as isize;
                let ok = p < l;
                let p = p.min(l - 1);
                let first = p - obs_steps as isize + 1;
                for j in 0..obs_steps {
                    let t = (first + j as isize).clamp(0, l - 1) as usize;
                    obs_norm.normalize(store.observations.row(r[t]), &mut w.obs);
                }
                for j in 0..horizon {
                    let t = (first + j as isize).clamp(0, l - 1) as usize;
                    act_norm.normalize(store.actions.row(r[t]), &mut w.act);
                }
                w.pos.push(p as u32);
                w.valid.push(ok);
            }
            for t in 0..max_len {
                if t < r.len() {
                    obs_norm.normalize(store.observations.row(r[t]), &mut w.steps);
                    act_norm.normalize(store.actions.row(r[t]), &mut w.steps);
                } else {
                    w.steps.extend(std::iter::repeat_n(0.0, od + ad));
                }
            }
        }
        Ok(w)
    }

    /// Window weights per segment, `S · W`: γ^pos for the discounted sums of CPL / UAPA, or
    /// 1/(valid windows) for the per-window mean of DPO-style losses; 0 for padding.
    pub fn weights(&self, discount: Discount) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.pos.len());
        for s in 0..self.segments {
            let idx = s * self.windows..(s + 1) * self.windows;
            let n = self.valid[idx.clone()]
                .iter()
                .filter(|&&v| v)
                .count()
                .max(1);
            for i in idx {
                out.push(if !self.valid[i] {
                    0.0
                } else {
                    match discount {
                        Discount::Gamma(g) => (g as f64).powi(self.pos[i] as i32) as f32,
                        Discount::Mean => 1.0 / n as f32,
                    }
                });
            }
        }
        out
    }
}

/// How a segment's windows are combined into its advantage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Discount {
    /// Σ_w γ^{pos_w} · (…)_w.
    Gamma(f32),
    /// The mean over the segment's windows.
    Mean,
}
