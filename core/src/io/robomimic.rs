//! Robomimic HDF5 datasets and rollouts, and the raw robosuite demo files they come from.
//!
//! Layout: `data/demo_N` groups (read in numeric order: HDF5 lists `demo_10` before
//! `demo_2`), each with `actions (T, A)`, optional `states (T, S)`, `rewards (T,)`,
//! `dones (T,)`, `obs/<key>` and `next_obs/<key>` per-step arrays, and attribute
//! `num_samples`. `data` carries `env_args` (JSON) and `total`; `mask/<filter_key>` lists
//! demo names (e.g. `train`, `valid`).
//!
//! Three variants are accepted:
//! * **dataset** — as robomimic's conversion scripts write it (`obs/`, `mask/`);
//! * **rollout** — as `run_trained_agent.py` writes it: no `mask/`, `obs/` only when asked
//!   for, `dones` all false;
//! * **robosuite raw** — teleoperation files with `states` and `actions` only and the
//!   environment named by `data@env` (robosuite's `collect_human_demonstrations.py`, or the
//!   RoboTurk layout with `env_args`, `total` and `num_samples`).

use std::collections::BTreeMap;
use std::path::Path;

use hdf5::Group;

use super::error::{ReadError, ReadResult};
use super::h5;
use crate::data::store::{Episode, EpisodeEnd, Matrix, Provenance, TrajectoryStore};

/// Which variant a file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Robomimic dataset with filter-key masks.
    Dataset,
    /// Rollouts written by robomimic's `run_trained_agent.py` (no masks).
    Rollout,
    /// Raw robosuite / RoboTurk demos: states and actions.
    RobosuiteRaw,
}

impl Variant {
    /// Name used in summaries.
    pub fn as_str(self) -> &'static str {
        match self {
            Variant::Dataset => "robomimic-dataset",
            Variant::Rollout => "robomimic-rollout",
            Variant::RobosuiteRaw => "robosuite-raw",
        }
    }
}

/// A robomimic-family file read into a [`TrajectoryStore`].
#[derive(Debug, Clone)]
pub struct RobomimicData {
    /// The transitions; one episode per demo, named `demo_N`.
    pub store: TrajectoryStore,
    /// Which variant the file is.
    pub variant: Variant,
    /// Environment name (`env_args.env_name`, or `data@env`).
    pub env_name: Option<String>,
    /// `data@env_args`, parsed.
    pub env_args: Option<serde_json::Value>,
    /// Filter keys and the demos they list.
    pub masks: BTreeMap<String, Vec<String>>,
    /// Observation keys that were skipped (images: rank > 2).
    pub skipped_obs: Vec<String>,
}

/// Options for [`read`].
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Observation keys to concatenate, in order; default: every low-dim key, sorted.
    pub obs_keys: Option<Vec<String>>,
    /// Read only the demos listed in `mask/<filter_key>`.
    pub filter_key: Option<String>,
}

/// `demo_12` → 12.
fn demo_number(name: &str) -> Option<u64> {
    name.strip_prefix("demo_")?.parse().ok()
}

/// Reads a robomimic dataset, rollout file or raw robosuite demo file.
pub fn read(path: &Path, opts: &ReadOptions) -> ReadResult<RobomimicData> {
    let file = h5::open(path)?;
    if !file.link_exists("data") {
        return Err(ReadError::MissingKey {
            path: path.to_path_buf(),
            key: "data".into(),
            found: file.member_names().ok().map(|m| m.join(", ")),
            hint: "robomimic and robosuite demo files keep their demos under data/demo_N".into(),
        });
    }
    let data = file
        .group("data")
        .map_err(|e| ReadError::hdf5(path, "data", e))?;
    let env_args_text = h5::attr_text(path, &data, "env_args")?;
    let env_args =
        match &env_args_text {
            Some(t) => Some(serde_json::from_str::<serde_json::Value>(t).map_err(|e| {
                ReadError::Value {
                    path: path.to_path_buf(),
                    key: "data@env_args".into(),
                    detail: format!("not valid JSON ({e})"),
                    hint: "env_args must be the JSON robomimic writes".into(),
                }
            })?),
            None => None,
        };
    let env_attr = h5::attr_text(path, &data, "env")?;
    let env_name = env_args
        .as_ref()
        .and_then(|a| a.get("env_name"))
        .and_then(|v| v.as_str())
        .map(str::to_string)
        .or(env_attr.clone());

    let masks = read_masks(path, &file)?;
    let mut names: Vec<(u64, String)> = data
        .member_names()
        .map_err(|e| ReadError::hdf5(path, "data", e))?
        .into_iter()
        .filter_map(|n| demo_number(&n).map(|k| (k, n)))
        .collect();
    names.sort();
    if let Some(fk) = &opts.filter_key {
        let keep = masks.get(fk).ok_or_else(|| ReadError::MissingKey {
            path: path.to_path_buf(),
            key: format!("mask/{fk}"),
            found: Some(masks.keys().cloned().collect::<Vec<_>>().join(", ")),
            hint: "choose one of the filter keys found".into(),
        })?;
        names.retain(|(_, n)| keep.contains(n));
    }
    if names.is_empty() {
        return Err(ReadError::MissingKey {
            path: path.to_path_buf(),
            key: "data/demo_*".into(),
            found: data.member_names().ok().map(|m| m.join(", ")),
            hint: "the file holds no demos".into(),
        });
    }

    let mut acc = Accumulator::default();
    // Each dataset is bounded on its own (h5::checked_size); demos hard-linked to the same
    // stored data could still add up without limit, so the total is bounded too.
    let budget = h5::decode_budget(path);
    for (_, name) in &names {
        let g = data
            .group(name)
            .map_err(|e| ReadError::hdf5(path, &format!("data/{name}"), e))?;
        acc.add_demo(path, &g, name, opts)?;
        h5::within_budget(path, &format!("data/{name}"), acc.bytes(), budget)?;
    }
    let has_obs = acc.obs.is_some();
    let has_rewards = acc.rewards_seen;
    let variant = if !masks.is_empty() {
        Variant::Dataset
    } else if has_obs || has_rewards || env_args.is_some() && acc.dones_seen {
        Variant::Rollout
    } else {
        Variant::RobosuiteRaw
    };

    if let Some(total) = h5::attr_int(path, &data, "total")? {
        // `total` counts all demos in the file, so compare only when all were read.
        if opts.filter_key.is_none() && total as usize != acc.rows {
            return Err(ReadError::Value {
                path: path.to_path_buf(),
                key: "data@total".into(),
                detail: format!("says {total} samples, the demos hold {}", acc.rows),
                hint: "the file is inconsistent; it may have been edited or cut short".into(),
            });
        }
    }

    let mut metadata = BTreeMap::new();
    for k in ["env", "date", "time", "repository_version", "uapa_demos"] {
        if let Some(v) = h5::attr_text(path, &data, k)? {
            metadata.insert(format!("data@{k}"), v);
        }
    }
    if let Some(t) = env_args_text {
        metadata.insert("data@env_args".into(), t);
    }
    let n = acc.rows;
    let store = TrajectoryStore {
        observations: acc.obs.unwrap_or_else(|| Matrix::empty(0)),
        next_observations: acc.next_obs,
        actions: acc.actions.unwrap_or_else(|| Matrix::empty(0)),
        rewards: has_rewards.then_some(acc.rewards),
        terminals: acc.dones,
        timeouts: vec![false; n],
        states: acc.states,
        episodes: acc.episodes,
        obs_keys: acc.obs_keys.unwrap_or_default(),
        metadata,
        provenance: Some(Provenance {
            format: variant.as_str().into(),
            path: path.to_path_buf(),
            // Hashing costs more than reading (SHA-256 of a 1 M-row file: ~4× the
            // read); whoever records provenance hashes (`io::sha256_file`).
            sha256: None,
        }),
    };
    store.check().map_err(|detail| ReadError::Value {
        path: path.to_path_buf(),
        key: "data".into(),
        detail,
        hint: "the demos' datasets disagree in length".into(),
    })?;
    Ok(RobomimicData {
        store,
        variant,
        env_name,
        env_args,
        masks,
        skipped_obs: acc.skipped,
    })
}

fn read_masks(path: &Path, file: &hdf5::File) -> ReadResult<BTreeMap<String, Vec<String>>> {
    let mut out = BTreeMap::new();
    if !file.link_exists("mask") {
        return Ok(out);
    }
    let g = file
        .group("mask")
        .map_err(|e| ReadError::hdf5(path, "mask", e))?;
    for k in g
        .member_names()
        .map_err(|e| ReadError::hdf5(path, "mask", e))?
    {
        let ds = h5::dataset(path, &g, &k, "")?;
        out.insert(k, h5::read_strings(path, &ds)?);
    }
    Ok(out)
}

/// Observation keys with their widths, in column order.
type ObsKeys = Vec<(String, usize)>;

#[derive(Default)]
struct Accumulator {
    rows: usize,
    actions: Option<Matrix<f32>>,
    obs: Option<Matrix<f32>>,
    next_obs: Option<Matrix<f32>>,
    obs_keys: Option<Vec<(String, usize)>>,
    states: Option<Matrix<f64>>,
    rewards: Vec<f32>,
    rewards_seen: bool,
    dones: Vec<bool>,
    dones_seen: bool,
    episodes: Vec<Episode>,
    skipped: Vec<String>,
}

/// Appends `m` to `slot`, insisting on the same width as earlier demos.
fn append<T: Copy>(
    path: &Path,
    key: &str,
    slot: &mut Option<Matrix<T>>,
    m: Matrix<T>,
    first: bool,
) -> ReadResult<()> {
    match slot {
        None if first => {
            *slot = Some(m);
            Ok(())
        }
        None => Err(ReadError::MissingKey {
            path: path.to_path_buf(),
            key: key.to_string(),
            found: None,
            hint: "earlier demos lack this dataset; all demos must have the same keys".into(),
        }),
        Some(acc) if acc.cols == m.cols => {
            acc.extend(&m);
            Ok(())
        }
        Some(acc) => Err(ReadError::Shape {
            path: path.to_path_buf(),
            key: key.to_string(),
            expected: format!("(T, {}) like the earlier demos", acc.cols),
            found: format!("({}, {})", m.rows, m.cols),
        }),
    }
}

impl Accumulator {
    /// Bytes held so far.
    fn bytes(&self) -> u64 {
        fn m<T>(x: &Option<Matrix<T>>) -> u64 {
            x.as_ref()
                .map_or(0, |m| (m.data.len() * std::mem::size_of::<T>()) as u64)
        }
        m(&self.actions)
            + m(&self.obs)
            + m(&self.next_obs)
            + m(&self.states)
            + (self.rewards.len() * 5) as u64
    }

    fn add_demo(
        &mut self,
        path: &Path,
        g: &Group,
        name: &str,
        opts: &ReadOptions,
    ) -> ReadResult<()> {
        let first = self.episodes.is_empty();
        let key = |k: &str| format!("data/{name}/{k}");
        let actions = h5::read_matrix_f32(
            path,
            &h5::dataset(
                path,
                g,
                "actions",
                "every demo needs actions (T, action_dim)",
            )?,
            None,
        )?;
        let t = actions.rows;
        if t == 0 {
            return Err(ReadError::Shape {
                path: path.to_path_buf(),
                key: key("actions"),
                expected: "(T, action_dim) with T > 0".into(),
                found: format!("(0, {})", actions.cols),
            });
        }
        if let Some(ns) = h5::attr_int(path, g, "num_samples")? {
            if ns as usize != t {
                return Err(ReadError::Value {
                    path: path.to_path_buf(),
                    key: format!("data/{name}@num_samples"),
                    detail: format!("says {ns}, actions has {t} rows"),
                    hint: "the demo is inconsistent".into(),
                });
            }
        }
        append(path, &key("actions"), &mut self.actions, actions, first)?;
        if g.link_exists("states") {
            let s = h5::read_matrix_f64(path, &h5::dataset(path, g, "states", "")?, Some(t))?;
            append(path, &key("states"), &mut self.states, s, first)?;
        } else if self.states.is_some() {
            return Err(ReadError::MissingKey {
                path: path.to_path_buf(),
                key: key("states"),
                found: None,
                hint: "earlier demos have states; all demos must have the same keys".into(),
            });
        }
        for (grp, slot_is_next) in [("obs", false), ("next_obs", true)] {
            if !g.link_exists(grp) {
                continue;
            }
            let og = g
                .group(grp)
                .map_err(|e| ReadError::hdf5(path, &key(grp), e))?;
            let (m, keys) = self.read_obs(path, &og, &key(grp), t, opts)?;
            if slot_is_next {
                append(path, &key(grp), &mut self.next_obs, m, first)?;
            } else {
                match &self.obs_keys {
                    Some(k) if *k != keys => {
                        return Err(ReadError::Shape {
                            path: path.to_path_buf(),
                            key: key(grp),
                            expected: format!("keys {k:?} like the earlier demos"),
                            found: format!("{keys:?}"),
                        })
                    }
                    _ => self.obs_keys = Some(keys),
                }
                append(path, &key(grp), &mut self.obs, m, first)?;
            }
        }
        let rewards = if g.link_exists("rewards") {
            self.rewards_seen = true;
            h5::read_column_f32(path, &h5::dataset(path, g, "rewards", "")?, Some(t))?
        } else {
            vec![0.0; t]
        };
        let dones = if g.link_exists("dones") {
            self.dones_seen = true;
            h5::read_flags(path, &h5::dataset(path, g, "dones", "")?, Some(t))?
        } else {
            vec![false; t]
        };
        let end = if *dones.last().expect("t > 0") {
            EpisodeEnd::Terminal
        } else {
            EpisodeEnd::Partial
        };
        self.episodes.push(Episode {
            start: self.rows,
            len: t,
            ret: g
                .link_exists("rewards")
                .then(|| rewards.iter().map(|&r| r as f64).sum()),
            end,
            name: Some(name.to_string()),
        });
        self.rewards.extend(rewards);
        self.dones.extend(dones);
        self.rows += t;
        Ok(())
    }

    fn read_obs(
        &mut self,
        path: &Path,
        og: &Group,
        prefix: &str,
        t: usize,
        opts: &ReadOptions,
    ) -> ReadResult<(Matrix<f32>, ObsKeys)> {
        let mut names = match &opts.obs_keys {
            Some(k) => k.clone(),
            None => og
                .member_names()
                .map_err(|e| ReadError::hdf5(path, prefix, e))?,
        };
        if opts.obs_keys.is_none() {
            names.sort();
        }
        let mut parts = Vec::new();
        let mut keys = Vec::new();
        for k in names {
            let ds = h5::dataset(path, og, &k, "the observation key is not in this demo")?;
            if ds.ndim() > 2 {
                let full = format!("{prefix}/{k}");
                if opts.obs_keys.is_some() {
                    return Err(ReadError::Shape {
                        path: path.to_path_buf(),
                        key: full,
                        expected: "(T, dim): a low-dimensional observation".into(),
                        found: format!("{:?} (an image?)", ds.shape()),
                    });
                }
                if !self.skipped.contains(&k) {
                    self.skipped.push(k);
                }
                continue;
            }
            let m = h5::read_matrix_f32(path, &ds, Some(t))?;
            keys.push((k, m.cols));
            parts.push(m);
        }
        let cols: usize = parts.iter().map(|p| p.cols).sum();
        let mut data = Vec::with_capacity(t * cols);
        for i in 0..t {
            for p in &parts {
                data.extend_from_slice(p.row(i));
            }
        }
        Ok((
            Matrix {
                rows: t,
                cols,
                data,
            },
            keys,
        ))
    }
}

/// How [`write()`] lays out a file.
#[derive(Debug, Clone, Default)]
pub struct WriteOptions {
    /// Write `obs/` and `next_obs/` (one key per entry of `store.obs_keys`).
    pub obs: bool,
    /// Filter keys to write under `mask/` (a dataset); none for a rollout file.
    pub masks: BTreeMap<String, Vec<String>>,
    /// `data@env_args` JSON.
    pub env_args: Option<serde_json::Value>,
    /// How uapa made the data (`data@uapa_demos` JSON: generator, noise levels, which
    /// actions were recorded; [`crate::envs::demos::write`]). robomimic's loaders ignore it.
    pub uapa_demos: Option<serde_json::Value>,
}

/// Writes `store` as a robomimic rollout (or, with masks, dataset) file, atomically. Each
/// episode becomes `data/demo_<i>` (or its own name).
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
    use hdf5::types::{FixedAscii, VarLenUnicode};
    let err = |k: &str, e: hdf5::Error| ReadError::hdf5(path, k, e);
    let f = hdf5::File::create(path).map_err(|e| err("/", e))?;
    let data = f.create_group("data").map_err(|e| err("data", e))?;
    // Counts are int64, as robomimic writes them: its loader's index arithmetic wraps on
    // uint64 attributes.
    data.new_attr::<i64>()
        .create("total")
        .and_then(|a| a.write_scalar(&(s.len() as i64)))
        .map_err(|e| err("data@total", e))?;
    for (key, json) in [("env_args", &o.env_args), ("uapa_demos", &o.uapa_demos)] {
        if let Some(v) = json {
            let t: VarLenUnicode = v.to_string().parse().expect("JSON has no NUL");
            data.new_attr::<VarLenUnicode>()
                .create(key)
                .and_then(|a| a.write_scalar(&t))
                .map_err(|e| err(&format!("data@{key}"), e))?;
        }
    }
    for (i, ep) in s.episodes.iter().enumerate() {
        let name = ep.name.clone().unwrap_or_else(|| format!("demo_{i}"));
        let g = data.create_group(&name).map_err(|e| err(&name, e))?;
        let (a, b) = (ep.start, ep.start + ep.len);
        let k = |x: &str| format!("data/{name}/{x}");
        g.new_attr::<i64>()
            .create("num_samples")
            .and_then(|at| at.write_scalar(&(ep.len as i64)))
            .map_err(|e| err(&k("@num_samples"), e))?;
        write2(&g, "actions", &s.actions.slice_rows(a, b)).map_err(|e| err(&k("actions"), e))?;
        if let Some(st) = &s.states {
            let m = st.slice_rows(a, b);
            let v = ndarray::ArrayView2::from_shape((m.rows, m.cols), &m.data).expect("shape");
            g.new_dataset_builder()
                .with_data(v)
                .create("states")
                .map_err(|e| err(&k("states"), e))?;
        }
        let rewards = s
            .rewards
            .as_ref()
            .map(|r| r[a..b].to_vec())
            .unwrap_or_else(|| vec![0.0; ep.len]);
        let rv: Vec<f64> = rewards.iter().map(|&r| r as f64).collect();
        g.new_dataset_builder()
            .with_data(ndarray::ArrayView1::from(&rv))
            .create("rewards")
            .map_err(|e| err(&k("rewards"), e))?;
        let dones: Vec<i64> = s.terminals[a..b].iter().map(|&d| d as i64).collect();
        g.new_dataset_builder()
            .with_data(ndarray::ArrayView1::from(&dones))
            .create("dones")
            .map_err(|e| err(&k("dones"), e))?;
        if o.obs {
            for (grp, src) in [
                ("obs", Some(&s.observations)),
                ("next_obs", s.next_observations.as_ref()),
            ] {
                let Some(src) = src else { continue };
                let og = g.create_group(grp).map_err(|e| err(&k(grp), e))?;
                let mut col = 0;
                for (key, w) in &s.obs_keys {
                    let mut m = Vec::with_capacity(ep.len * w);
                    for r in a..b {
                        m.extend_from_slice(&src.row(r)[col..col + w]);
                    }
                    let mm = Matrix::new(ep.len, *w, m).expect("shape");
                    write2(&og, key, &mm).map_err(|e| err(&k(&format!("{grp}/{key}")), e))?;
                    col += w;
                }
            }
        }
    }
    if !o.masks.is_empty() {
        let mg = f.create_group("mask").map_err(|e| err("mask", e))?;
        for (key, demos) in &o.masks {
            // Demo names come from episode names, which a file read earlier may have set.
            let v: Vec<FixedAscii<64>> = demos
                .iter()
                .map(|d| {
                    FixedAscii::from_ascii(d.as_bytes()).map_err(|_| ReadError::Value {
                        path: path.to_path_buf(),
                        key: format!("mask/{key}"),
                        detail: format!("demo name {d:?} is not ASCII of at most 64 bytes"),
                        hint: "rename the episodes (demo_N) before writing".into(),
                    })
                })
                .collect::<ReadResult<_>>()?;
            mg.new_dataset_builder()
                .with_data(ndarray::ArrayView1::from(&v))
                .create(key.as_str())
                .map_err(|e| err(&format!("mask/{key}"), e))?;
        }
    }
    f.close().map_err(|e| err("/", e))
}

fn write2(g: &Group, name: &str, m: &Matrix<f32>) -> hdf5::Result<()> {
    let v: Vec<f64> = m.data.iter().map(|&x| x as f64).collect();
    let a = ndarray::ArrayView2::from_shape((m.rows, m.cols), &v).expect("shape");
    g.new_dataset_builder().with_data(a).create(name)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_numbers_sort_numerically() {
        let mut v: Vec<_> = ["demo_10", "demo_2", "demo_1"]
            .iter()
            .filter_map(|n| demo_number(n).map(|k| (k, *n)))
            .collect();
        v.sort();
        assert_eq!(
            v.iter().map(|x| x.1).collect::<Vec<_>>(),
            ["demo_1", "demo_2", "demo_10"]
        );
        assert_eq!(demo_number("mask"), None);
    }
}
