//! D4RL gym-mujoco HDF5 files (v0/v1/v2): reader and a writer of the same layout.
//!
//! Layout: `observations (N, obs_dim)`, `actions (N, act_dim)`, `rewards (N,)`,
//! `terminals (N,)`, `timeouts (N,)`, optional `next_observations (N, obs_dim)`,
//! `infos/*` (per-row arrays such as `infos/qpos`, `infos/qvel`) and `metadata/*` (scalar
//! datasets, not attributes). The reader accepts f32 or f64 data, bool/u8/float flags,
//! `(N,)` or `(N, 1)` columns and gzip-compressed chunks (decoded by libhdf5).
//!
//! Episodes end where `terminals || timeouts`; a trailing run with neither flag is kept as a
//! partial episode. Published preference indices point into D4RL's `qlearning_dataset`
//! index space, which drops the last row and every timeout row: see
//! [`TrajectoryStore::qlearning_rows`].

use std::collections::BTreeMap;
use std::path::Path;

use hdf5::Group;

use super::error::{ReadError, ReadResult};
use super::h5;
use crate::data::store::{Matrix, Provenance, TrajectoryStore};

/// Episode length D4RL assumes for gym-mujoco v0 files that lack `timeouts`.
pub const DEFAULT_MAX_EPISODE_STEPS: usize = 1000;

/// Options for [`read`].
#[derive(Debug, Clone)]
pub struct ReadOptions {
    /// Used only when a file has no `timeouts`: D4RL then marks every
    /// `max_episode_steps`-th step of an episode as a time-out.
    pub max_episode_steps: usize,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            max_episode_steps: DEFAULT_MAX_EPISODE_STEPS,
        }
    }
}

const HINT_KEYS: &str =
    "a D4RL file needs observations, actions, rewards and terminals; is this a D4RL dataset?";

/// Reads a D4RL HDF5 file into a [`TrajectoryStore`].
pub fn read(path: &Path, opts: &ReadOptions) -> ReadResult<TrajectoryStore> {
    let file = h5::open(path)?;
    let root: &Group = &file;
    let actions_ds = h5::dataset(path, root, "actions", HINT_KEYS)?;
    let actions = h5::read_matrix_f32(path, &actions_ds, None)?;
    let n = actions.rows;
    let obs = h5::read_matrix_f32(
        path,
        &h5::dataset(path, root, "observations", HINT_KEYS)?,
        Some(n),
    )?;
    let rewards = h5::read_column_f32(
        path,
        &h5::dataset(path, root, "rewards", HINT_KEYS)?,
        Some(n),
    )?;
    let terminals = h5::read_flags(
        path,
        &h5::dataset(path, root, "terminals", HINT_KEYS)?,
        Some(n),
    )?;
    let mut metadata = BTreeMap::new();
    let timeouts = if root.link_exists("timeouts") {
        h5::read_flags(path, &h5::dataset(path, root, "timeouts", "")?, Some(n))?
    } else {
        metadata.insert(
            "uapa/timeouts".to_string(),
            format!(
                "absent in file; synthesised every {} steps as D4RL does",
                opts.max_episode_steps
            ),
        );
        synth_timeouts(&terminals, opts.max_episode_steps)
    };
    let next_observations = if root.link_exists("next_observations") {
        let m = h5::read_matrix_f32(
            path,
            &h5::dataset(path, root, "next_observations", "")?,
            Some(n),
        )?;
        if m.cols != obs.cols {
            return Err(ReadError::Shape {
                path: path.to_path_buf(),
                key: "next_observations".into(),
                expected: format!("(N, {}) like observations", obs.cols),
                found: format!("({}, {})", m.rows, m.cols),
            });
        }
        Some(m)
    } else {
        None
    };

    let states = read_states(path, root, n, &mut metadata)?;
    if root.link_exists("metadata") {
        let g = root
            .group("metadata")
            .map_err(|e| ReadError::hdf5(path, "metadata", e))?;
        walk_metadata(path, &g, "metadata", &mut metadata, &mut 0)?;
    }

    let episodes = TrajectoryStore::episodes_from_flags(&terminals, &timeouts, Some(&rewards));
    let store = TrajectoryStore {
        observations: obs,
        next_observations,
        actions,
        rewards: Some(rewards),
        terminals,
        timeouts,
        states,
        episodes,
        obs_keys: Vec::new(),
        metadata,
        provenance: Some(Provenance {
            format: "d4rl".into(),
            path: path.to_path_buf(),
            // Hashing costs more than reading (SHA-256 of a 1 M-row file: ~4× the
            // read); whoever records provenance hashes (`io::sha256_file`).
            sha256: None,
        }),
    };
    store.check().map_err(|detail| ReadError::Value {
        path: path.to_path_buf(),
        key: "/".into(),
        detail,
        hint: "the file's columns disagree".into(),
    })?;
    Ok(store)
}

/// D4RL's rule for files without `timeouts`, replicated from `qlearning_dataset`: a step is a
/// time-out when its `episode_step` counter reaches `max_steps - 1`. The counter resets to 0 on
/// a time-out, and on a terminal it resets *before* the increment, so the episode after a
/// terminal starts counting at 1 — a quirk of D4RL that this keeps, so indices line up.
fn synth_timeouts(terminals: &[bool], max_steps: usize) -> Vec<bool> {
    let mut out = vec![false; terminals.len()];
    let mut step = 0usize;
    for (i, &t) in terminals.iter().enumerate() {
        if step + 1 == max_steps {
            out[i] = true;
            step = 0;
            continue;
        }
        if t {
            step = 0;
        }
        step += 1;
    }
    out
}

/// `infos/qpos` and `infos/qvel`, when both are per-row, become the simulator state.
fn read_states(
    path: &Path,
    root: &Group,
    n: usize,
    metadata: &mut BTreeMap<String, String>,
) -> ReadResult<Option<Matrix<f64>>> {
    if !root.link_exists("infos") {
        return Ok(None);
    }
    let infos = root
        .group("infos")
        .map_err(|e| ReadError::hdf5(path, "infos", e))?;
    let names = infos
        .member_names()
        .map_err(|e| ReadError::hdf5(path, "infos", e))?;
    metadata.insert("infos".into(), names.join(","));
    if !(infos.link_exists("qpos") && infos.link_exists("qvel")) {
        return Ok(None);
    }
    let qpos = h5::read_matrix_f64(path, &h5::dataset(path, &infos, "qpos", "")?, Some(n))?;
    let qvel = h5::read_matrix_f64(path, &h5::dataset(path, &infos, "qvel", "")?, Some(n))?;
    let cols = qpos.cols + qvel.cols;
    let mut data = Vec::with_capacity(n * cols);
    for i in 0..n {
        data.extend_from_slice(qpos.row(i));
        data.extend_from_slice(qvel.row(i));
    }
    metadata.insert(
        "uapa/state_layout".into(),
        format!("qpos[{}] ++ qvel[{}]", qpos.cols, qvel.cols),
    );
    Ok(Some(Matrix {
        rows: n,
        cols,
        data,
    }))
}

/// Deepest `metadata/…` group read, and most links followed: HDF5 hard links can make a
/// group its own descendant, so an unbounded walk of a crafted file would never end.
const METADATA_DEPTH: usize = 8;
const METADATA_LINKS: usize = 4096;

fn walk_metadata(
    path: &Path,
    g: &Group,
    prefix: &str,
    out: &mut BTreeMap<String, String>,
    links: &mut usize,
) -> ReadResult<()> {
    if prefix.matches('/').count() >= METADATA_DEPTH {
        return Ok(());
    }
    let names = g
        .member_names()
        .map_err(|e| ReadError::hdf5(path, prefix, e))?;
    for name in names {
        *links += 1;
        if *links > METADATA_LINKS {
            return Ok(());
        }
        let key = format!("{prefix}/{name}");
        if let Ok(sub) = g.group(&name) {
            walk_metadata(path, &sub, &key, out, links)?;
        } else if let Ok(ds) = g.dataset(&name) {
            // The shape's product, checked: a crafted shape can overflow it.
            let one = ds.shape().iter().try_fold(1usize, |a, &d| a.checked_mul(d)) == Some(1);
            let text = if one {
                h5::scalar_text(path, &key, &ds)?
            } else {
                format!("<array {:?}>", ds.shape())
            };
            out.insert(key, text);
        }
    }
    Ok(())
}

/// How [`write()`] lays out a file. The defaults match files published by D4RL (float32 data,
/// bool flags, `(N,)` columns, no compression); the other settings produce the variants that
/// older D4RL versions and third-party tools write, which the reader must also accept.
#[derive(Debug, Clone, Default)]
pub struct WriteOptions {
    /// Store observations/actions/rewards as float64.
    pub float64: bool,
    /// Element type of `terminals` / `timeouts`.
    pub flags: FlagType,
    /// Store per-row columns as `(N, 1)` instead of `(N,)`.
    pub column_2d: bool,
    /// gzip level (chunked datasets), or none.
    pub gzip: Option<u8>,
    /// Also write `next_observations` (from the store, or shifted observations).
    pub next_observations: bool,
    /// Omit `timeouts` (as some v0 files do).
    pub omit_timeouts: bool,
    /// Split `store.states` into `infos/qpos` (this many columns) and `infos/qvel` (the
    /// rest), as D4RL stores MuJoCo states; without it states go to `infos/states`.
    pub qpos_dim: Option<usize>,
}

/// Element type used for flag columns by [`write()`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum FlagType {
    /// HDF5 enum of FALSE/TRUE, as h5py writes numpy bools.
    #[default]
    Bool,
    /// `uint8` 0/1.
    U8,
    /// `float32` 0.0/1.0.
    F32,
}

/// Writes `store` in D4RL layout to `path` atomically (temporary file, then rename).
pub fn write(path: &Path, store: &TrajectoryStore, opts: &WriteOptions) -> ReadResult<()> {
    let tmp = super::tmp_path(path);
    let res = write_to(&tmp, store, opts);
    match res {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| ReadError::io(path, e)),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn write_to(path: &Path, s: &TrajectoryStore, o: &WriteOptions) -> ReadResult<()> {
    let f = hdf5::File::create(path).map_err(|e| ReadError::hdf5(path, "/", e))?;
    let n = s.len();
    let e = |k: &str| {
        let k = k.to_string();
        move |err: hdf5::Error| ReadError::hdf5(path, &k, err)
    };
    write_matrix(&f, "observations", &s.observations, o).map_err(e("observations"))?;
    write_matrix(&f, "actions", &s.actions, o).map_err(e("actions"))?;
    if o.next_observations {
        let next = match &s.next_observations {
            Some(m) => m.clone(),
            None => shifted(&s.observations),
        };
        write_matrix(&f, "next_observations", &next, o).map_err(e("next_observations"))?;
    }
    let rewards = s.rewards.clone().unwrap_or_else(|| vec![0.0; n]);
    write_column(&f, "rewards", &rewards, o).map_err(e("rewards"))?;
    write_flags(&f, "terminals", &s.terminals, o).map_err(e("terminals"))?;
    if !o.omit_timeouts {
        write_flags(&f, "timeouts", &s.timeouts, o).map_err(e("timeouts"))?;
    }
    if let Some(states) = &s.states {
        let infos = f.create_group("infos").map_err(e("infos"))?;
        match o.qpos_dim {
            Some(nq) if nq <= states.cols => {
                let split = |from: usize, to: usize| {
                    let mut d = Vec::with_capacity(states.rows * (to - from));
                    for r in 0..states.rows {
                        d.extend_from_slice(&states.row(r)[from..to]);
                    }
                    Matrix::new(states.rows, to - from, d).expect("shape")
                };
                write_f64(&infos, "qpos", &split(0, nq)).map_err(e("infos/qpos"))?;
                write_f64(&infos, "qvel", &split(nq, states.cols)).map_err(e("infos/qvel"))?;
            }
            Some(nq) => {
                return Err(ReadError::Value {
                    path: path.to_path_buf(),
                    key: "infos/qpos".into(),
                    detail: format!("qpos_dim {nq} exceeds the state width {}", states.cols),
                    hint: "this is a bug in the caller".into(),
                })
            }
            None => write_f64(&infos, "states", states).map_err(e("infos/states"))?,
        }
    }
    if !s.metadata.is_empty() {
        let g = f.create_group("metadata").map_err(e("metadata"))?;
        for (k, v) in &s.metadata {
            // Nested keys are flattened: D4RL readers only look at the leaf names.
            let name = k.trim_start_matches("metadata/").replace('/', ".");
            let text: hdf5::types::VarLenUnicode = v
                .parse()
                .map_err(|_| ReadError::hdf5(path, k, "metadata value is not valid text"))?;
            g.new_dataset::<hdf5::types::VarLenUnicode>()
                .shape(())
                .create(name.as_str())
                .and_then(|d| d.write_scalar(&text))
                .map_err(e(k))?;
        }
    }
    f.close().map_err(e("/"))
}

fn shifted(obs: &Matrix<f32>) -> Matrix<f32> {
    let mut data = Vec::with_capacity(obs.data.len());
    for i in 0..obs.rows {
        data.extend_from_slice(obs.row((i + 1).min(obs.rows.saturating_sub(1))));
    }
    Matrix {
        rows: obs.rows,
        cols: obs.cols,
        data,
    }
}

fn builder(g: &Group, o: &WriteOptions, rows: usize) -> hdf5::DatasetBuilder {
    let b = g.new_dataset_builder();
    match o.gzip {
        // Chunking is required for filters; an empty dataset cannot be chunked.
        Some(level) if rows > 0 => b.deflate(level),
        _ => b,
    }
}

fn write_matrix(g: &Group, name: &str, m: &Matrix<f32>, o: &WriteOptions) -> hdf5::Result<()> {
    let shape = (m.rows, m.cols);
    if o.float64 {
        let v: Vec<f64> = m.data.iter().map(|&x| x as f64).collect();
        let a = ndarray::ArrayView2::from_shape(shape, &v).expect("shape matches");
        builder(g, o, m.rows).with_data(a).create(name)?;
    } else {
        let a = ndarray::ArrayView2::from_shape(shape, &m.data).expect("shape matches");
        builder(g, o, m.rows).with_data(a).create(name)?;
    }
    Ok(())
}

fn write_f64(g: &Group, name: &str, m: &Matrix<f64>) -> hdf5::Result<()> {
    let a = ndarray::ArrayView2::from_shape((m.rows, m.cols), &m.data).expect("shape matches");
    g.new_dataset_builder().with_data(a).create(name)?;
    Ok(())
}

fn write_column(g: &Group, name: &str, v: &[f32], o: &WriteOptions) -> hdf5::Result<()> {
    if o.float64 {
        let v: Vec<f64> = v.iter().map(|&x| x as f64).collect();
        column(g, name, &v, o)
    } else {
        column(g, name, v, o)
    }
}

fn column<T: hdf5::H5Type>(g: &Group, name: &str, v: &[T], o: &WriteOptions) -> hdf5::Result<()> {
    if o.column_2d {
        let a = ndarray::ArrayView2::from_shape((v.len(), 1), v).expect("shape matches");
        builder(g, o, v.len()).with_data(a).create(name)?;
    } else {
        let a = ndarray::ArrayView1::from(v);
        builder(g, o, v.len()).with_data(a).create(name)?;
    }
    Ok(())
}

fn write_flags(g: &Group, name: &str, v: &[bool], o: &WriteOptions) -> hdf5::Result<()> {
    match o.flags {
        FlagType::Bool => column(g, name, v, o),
        FlagType::U8 => {
            let u: Vec<u8> = v.iter().map(|&b| b as u8).collect();
            column(g, name, &u, o)
        }
        FlagType::F32 => {
            let u: Vec<f32> = v.iter().map(|&b| b as u8 as f32).collect();
            column(g, name, &u, o)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthesised_timeouts_follow_d4rl_counter() {
        // max 3 steps: rows 2 and 5 time out; after the terminal at row 6 the counter
        // restarts at 1 (D4RL's quirk), so row 8 — not row 9 — times out.
        let t = [
            false, false, false, false, false, false, true, false, false, false,
        ];
        let got = synth_timeouts(&t, 3);
        let want = [
            false, false, true, false, false, true, false, false, true, false,
        ];
        assert_eq!(got, want);
    }
}
