//! The worker protocol's replies, parsed and checked (protocol in
//! `docs/formats/env-worker.md`). Pure functions of a line of text, so the parser is fuzzed on
//! its own (`fuzz/fuzz_targets/worker_reply.rs`) without a Python process.
//!
//! A worker is our own script, but it runs a simulator that can diverge: every number a
//! reply carries is checked to be finite, and every width to fit the arithmetic done on it,
//! so a broken reply is an error naming the field, never a panic or a NaN fed to a policy.

use std::collections::BTreeMap;

use serde_json::Value;

/// Largest width of one observation key, action or state the library accepts from a worker
/// (the widest real one, Transport's state, has a few hundred values).
pub const MAX_WIDTH: u64 = 1 << 20;

/// Most privileged constants a `make` reply may name, and most values in one.
const MAX_PRIVILEGED: usize = 64;

/// What a worker reports about its task when it starts.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerSpec {
    /// Observation keys and widths, in the order they are concatenated (robomimic's
    /// low-dim keys for robosuite tasks, `observation` for Franka Kitchen).
    pub obs_keys: Vec<(String, usize)>,
    /// Action width.
    pub act_dim: usize,
    /// Sub-tasks of a success.
    pub tasks: u32,
    /// Width of the simulator state (`Env::state`).
    pub state_dim: usize,
    /// The environment's construction arguments, in robomimic's `env_args` form.
    pub env_args: Value,
    /// MuJoCo body names (world first) and parent bodies, for recordings.
    pub bodies: Vec<String>,
    /// Parent of each body.
    pub parents: Vec<usize>,
    /// Scene constants the scripted experts read and the observation lacks, by name
    /// (protocol 2; e.g. `can_bin`, `square_peg`): finite numbers, at most 64 names of at
    /// most 64 values.
    pub privileged: BTreeMap<String, Vec<f64>>,
    /// The MJCF file the worker's simulator was built from, where the task has one
    /// (Franka Kitchen; robosuite generates its models): the Kitchen expert loads it for
    /// the arm's kinematics.
    pub model_file: Option<std::path::PathBuf>,
}

impl WorkerSpec {
    /// The spec of a worker that has not answered `make` yet.
    pub fn empty() -> Self {
        WorkerSpec {
            obs_keys: Vec::new(),
            act_dim: 0,
            tasks: 1,
            state_dim: 0,
            env_args: Value::Null,
            bodies: Vec::new(),
            parents: Vec::new(),
            privileged: BTreeMap::new(),
            model_file: None,
        }
    }

    /// The privileged constant `name` with `len` values, or an error saying the worker
    /// lacks it (a worker older than the expert that asks).
    pub fn constant(&self, name: &str, len: usize) -> Result<&[f64], String> {
        match self.privileged.get(name) {
            Some(v) if v.len() == len => Ok(v),
            Some(v) => Err(format!(
                "the worker's privileged `{name}` has {} values, expected {len}",
                v.len()
            )),
            None => Err(format!(
                "the worker sends no privileged `{name}` (it has: {:?})",
                self.privileged.keys().collect::<Vec<_>>()
            )),
        }
    }

    /// Observation width: the sum of the keys' widths (fits: [`spec`] bounds each width).
    pub fn obs_dim(&self) -> usize {
        self.obs_keys.iter().map(|k| k.1).sum()
    }
}

/// A `reset` reply.
#[derive(Debug, Clone, PartialEq)]
pub struct ResetReply {
    /// First observation.
    pub obs: Vec<f64>,
    /// Simulator state.
    pub state: Vec<f64>,
    /// Body positions; empty when the reply has none.
    pub xpos: Vec<[f64; 3]>,
}

/// A `step` reply.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReply {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Reward of the step.
    pub reward: f64,
    /// The episode ended inside the task.
    pub terminated: bool,
    /// Sub-tasks completed so far.
    pub tasks_done: u32,
    /// Simulator state after the step.
    pub state: Vec<f64>,
    /// Body positions; empty when the reply has none.
    pub xpos: Vec<[f64; 3]>,
}

/// Parses one reply line: JSON with `"ok": true`, else the worker's `error` text.
pub fn parse_line(line: &str) -> Result<Value, String> {
    let v: Value = serde_json::from_str(line).map_err(|e| {
        // Python's json writes NaN and Infinity, which JSON (and serde_json) refuse: say
        // what that means instead of a bare syntax error.
        let nonfinite = ["NaN", "Infinity"].iter().any(|t| line.contains(t));
        let why = if nonfinite {
            "holds NaN or Infinity (the simulator diverged?)".to_string()
        } else {
            format!("is not JSON ({e})")
        };
        format!("reply {why}: {}", clip(line))
    })?;
    if v.get("ok") == Some(&Value::Bool(true)) {
        Ok(v)
    } else {
        Err(v
            .get("error")
            .and_then(Value::as_str)
            .unwrap_or("reply without `ok`")
            .to_string())
    }
}

/// The first 200 characters of a line (on a character boundary).
fn clip(line: &str) -> String {
    match line.char_indices().nth(200) {
        Some((i, _)) => format!("{}…", &line[..i]),
        None => line.to_string(),
    }
}

/// The finite number array `key`.
fn floats(v: &Value, key: &str) -> Result<Vec<f64>, String> {
    finite(v.get(key), key)
}

/// `x` as an array of finite numbers, named `key` in errors.
fn finite(x: Option<&Value>, key: &str) -> Result<Vec<f64>, String> {
    let a = x
        .and_then(Value::as_array)
        .and_then(|a| a.iter().map(Value::as_f64).collect::<Option<Vec<f64>>>())
        .ok_or_else(|| format!("reply has no number array `{key}`"))?;
    match a.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(format!("`{key}[{i}]` is {}, not a finite number", a[i])),
        None => Ok(a),
    }
}

/// Body positions (`xpos`, flattened nbody × 3); empty when the reply has none.
fn positions(v: &Value) -> Result<Vec<[f64; 3]>, String> {
    if v.get("xpos").is_none() {
        return Ok(Vec::new());
    }
    let f = floats(v, "xpos")?;
    if f.len() % 3 != 0 {
        return Err(format!(
            "`xpos` has {} values, not a multiple of 3",
            f.len()
        ));
    }
    Ok(f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// An integer field no larger than `max`.
fn bounded(v: &Value, k: &str, max: u64) -> Result<u64, String> {
    let n = v
        .get(k)
        .and_then(Value::as_u64)
        .ok_or(format!("`make` reply has no integer `{k}`"))?;
    if n > max {
        return Err(format!("`make` reply's `{k}` = {n} exceeds {max}"));
    }
    Ok(n)
}

/// The `privileged` object of a `make` reply (absent: none): names to finite number arrays.
fn privileged(v: &Value) -> Result<BTreeMap<String, Vec<f64>>, String> {
    let Some(p) = v.get("privileged") else {
        return Ok(BTreeMap::new());
    };
    let p = p
        .as_object()
        .ok_or("`make` reply's `privileged` is not an object of number arrays")?;
    if p.len() > MAX_PRIVILEGED {
        return Err(format!(
            "`make` reply names {} privileged constants, more than {MAX_PRIVILEGED}",
            p.len()
        ));
    }
    let mut out = BTreeMap::new();
    for (name, x) in p {
        if x.as_array().is_some_and(|a| a.len() > MAX_PRIVILEGED) {
            return Err(format!(
                "`make` reply's privileged `{name}` has more than {MAX_PRIVILEGED} values"
            ));
        }
        let values =
            finite(Some(x), name).map_err(|e| format!("`make` reply's privileged: {e}"))?;
        out.insert(name.clone(), values);
    }
    Ok(out)
}

/// Parses a `make` reply (checked with [`parse_line`] first) speaking `protocol`.
pub fn spec(v: &Value, protocol: u32) -> Result<WorkerSpec, String> {
    let found = v.get("protocol").and_then(Value::as_u64);
    if found != Some(protocol as u64) {
        return Err(format!(
            "worker speaks protocol {found:?}, this library {protocol}"
        ));
    }
    let obs_keys = v
        .get("obs_keys")
        .and_then(Value::as_array)
        .and_then(|a| {
            a.iter()
                .map(|kv| Some((kv.get(0)?.as_str()?.to_string(), kv.get(1)?.as_u64()?)))
                .collect::<Option<Vec<_>>>()
        })
        .ok_or("`make` reply has no `obs_keys` list of [name, width]")?;
    if let Some((name, w)) = obs_keys.iter().find(|k| k.1 > MAX_WIDTH) {
        return Err(format!(
            "`make` reply's observation key `{name}` has width {w}, more than {MAX_WIDTH}"
        ));
    }
    // At most input-length keys of at most MAX_WIDTH each: the sum fits a u64, and is
    // bounded too so an observation vector of that width can be allocated.
    let total: u64 = obs_keys.iter().map(|k| k.1).sum();
    if total > MAX_WIDTH {
        return Err(format!(
            "`make` reply's observation keys add up to {total} values, more than {MAX_WIDTH}"
        ));
    }
    let tasks = bounded(v, "tasks", u32::MAX as u64)? as u32;
    let bodies: Vec<String> = v
        .get("bodies")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    let parents: Vec<usize> = v
        .get("parents")
        .and_then(Value::as_array)
        .map(|a| a.iter().filter_map(Value::as_u64).collect::<Vec<u64>>())
        .unwrap_or_default()
        .into_iter()
        .map(|p| usize::try_from(p).unwrap_or(usize::MAX))
        .collect();
    if let Some(p) = parents.iter().find(|&&p| p >= bodies.len()) {
        return Err(format!(
            "`make` reply names parent body {p}, but lists {} bodies",
            bodies.len()
        ));
    }
    let privileged = privileged(v)?;
    Ok(WorkerSpec {
        obs_keys: obs_keys.into_iter().map(|(n, w)| (n, w as usize)).collect(),
        act_dim: bounded(v, "act_dim", MAX_WIDTH)? as usize,
        tasks,
        state_dim: bounded(v, "state_dim", MAX_WIDTH)? as usize,
        env_args: v.get("env_args").cloned().unwrap_or(Value::Null),
        bodies,
        parents,
        privileged,
        model_file: v
            .get("model_file")
            .and_then(Value::as_str)
            .map(std::path::PathBuf::from),
    })
}

/// Parses a `reset` reply.
pub fn reset(v: &Value, spec: &WorkerSpec) -> Result<ResetReply, String> {
    let obs = observation(v, spec)?;
    Ok(ResetReply {
        obs,
        state: floats(v, "state")?,
        xpos: positions(v)?,
    })
}

fn observation(v: &Value, spec: &WorkerSpec) -> Result<Vec<f64>, String> {
    let obs = floats(v, "obs")?;
    if obs.len() != spec.obs_dim() {
        return Err(format!(
            "reply has {} observation values, expected {}",
            obs.len(),
            spec.obs_dim()
        ));
    }
    Ok(obs)
}

/// Parses a `step` reply.
pub fn step(v: &Value, spec: &WorkerSpec) -> Result<StepReply, String> {
    let obs = observation(v, spec)?;
    let state = floats(v, "state")?;
    let xpos = positions(v)?;
    let reward = v.get("reward").and_then(Value::as_f64);
    let terminated = v.get("terminated").and_then(Value::as_bool);
    let done = v.get("tasks_done").and_then(Value::as_u64);
    match (reward, terminated, done) {
        (Some(reward), Some(terminated), Some(done)) => {
            if !reward.is_finite() {
                return Err(format!("`reward` is {reward}, not a finite number"));
            }
            if done > spec.tasks as u64 {
                return Err(format!(
                    "`tasks_done` = {done}, but the task has {} sub-tasks",
                    spec.tasks
                ));
            }
            Ok(StepReply {
                obs,
                reward,
                terminated,
                tasks_done: done as u32,
                state,
                xpos,
            })
        }
        _ => Err("reply lacks reward/terminated/tasks_done".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn make_reply() -> Value {
        parse_line(
            r#"{"ok": true, "protocol": 1, "obs_keys": [["object", 3], ["eef", 2]],
                "act_dim": 7, "tasks": 1, "state_dim": 4, "bodies": ["world", "a"],
                "parents": [0, 0]}"#,
        )
        .unwrap()
    }

    #[test]
    fn a_make_reply_gives_the_spec() {
        let s = spec(&make_reply(), 1).unwrap();
        assert_eq!(s.obs_dim(), 5);
        assert_eq!((s.act_dim, s.tasks, s.state_dim), (7, 1, 4));
        assert!(spec(&make_reply(), 2).unwrap_err().contains("protocol"));
    }

    #[test]
    fn privileged_constants_are_read_and_checked() {
        assert!(spec(&make_reply(), 1).unwrap().privileged.is_empty());
        // `model_file` is optional: absent, none; a string, that path.
        assert_eq!(spec(&make_reply(), 1).unwrap().model_file, None);
        let mut v = make_reply();
        v["model_file"] = serde_json::json!("/x/kitchen_env_model.xml");
        assert_eq!(
            spec(&v, 1).unwrap().model_file,
            Some(std::path::PathBuf::from("/x/kitchen_env_model.xml"))
        );
        let with = |p: &str| {
            let mut v = make_reply();
            v["privileged"] = serde_json::from_str(p).unwrap();
            spec(&v, 1)
        };
        let s = with(r#"{"square_peg": [0.23, 0.1, 0.85]}"#).unwrap();
        assert_eq!(s.constant("square_peg", 3).unwrap(), [0.23, 0.1, 0.85]);
        assert!(s
            .constant("square_peg", 2)
            .unwrap_err()
            .contains("expected 2"));
        assert!(s
            .constant("can_bin", 5)
            .unwrap_err()
            .contains("no privileged `can_bin`"));
        assert!(with(r#"[1, 2]"#).unwrap_err().contains("not an object"));
        assert!(with(r#"{"a": ["x"]}"#).unwrap_err().contains("`a`"));
        let long = format!(r#"{{"a": [{}]}}"#, vec!["1"; 65].join(","));
        assert!(with(&long).unwrap_err().contains("more than 64 values"));
    }

    #[test]
    fn widths_that_would_overflow_are_refused() {
        let v = parse_line(&format!(
            r#"{{"ok": true, "protocol": 1, "obs_keys": [["a", {m}], ["b", {m}]],
                "act_dim": 1, "tasks": 1, "state_dim": 1}}"#,
            m = u64::MAX
        ))
        .unwrap();
        assert!(spec(&v, 1).unwrap_err().contains("width"));
        let v = parse_line(
            r#"{"ok": true, "protocol": 1, "obs_keys": [["a", 1048576], ["b", 1048576]],
                "act_dim": 1, "tasks": 1, "state_dim": 1}"#,
        )
        .unwrap();
        assert!(spec(&v, 1).unwrap_err().contains("add up"));
        let v = parse_line(
            r#"{"ok": true, "protocol": 1, "obs_keys": [], "act_dim": 1,
                "tasks": 4294967296, "state_dim": 1}"#,
        )
        .unwrap();
        assert!(spec(&v, 1).unwrap_err().contains("tasks"));
    }

    #[test]
    fn step_replies_are_checked() {
        let s = spec(&make_reply(), 1).unwrap();
        let ok = r#"{"ok": true, "obs": [1, 2, 3, 4, 5], "state": [0], "reward": 0.5,
                     "terminated": false, "tasks_done": 1, "xpos": [0, 0, 0, 1, 1, 1]}"#;
        let r = step(&parse_line(ok).unwrap(), &s).unwrap();
        assert_eq!((r.reward, r.tasks_done, r.xpos.len()), (0.5, 1, 2));
        let short = ok.replace("[1, 2, 3, 4, 5]", "[1, 2]");
        assert!(step(&parse_line(&short).unwrap(), &s)
            .unwrap_err()
            .contains("expected 5"));
        let many = ok.replace("\"tasks_done\": 1", "\"tasks_done\": 2");
        assert!(step(&parse_line(&many).unwrap(), &s)
            .unwrap_err()
            .contains("sub-tasks"));
        let torn = ok.replace("[0, 0, 0, 1, 1, 1]", "[0, 0]");
        assert!(step(&parse_line(&torn).unwrap(), &s)
            .unwrap_err()
            .contains("multiple of 3"));
        let huge = ok.replace("0.5", "1e999");
        assert!(parse_line(&huge).is_err() || step(&parse_line(&huge).unwrap(), &s).is_err());
    }

    #[test]
    fn python_nan_and_errors_are_named() {
        let e = parse_line(r#"{"ok": true, "obs": [NaN]}"#).unwrap_err();
        assert!(e.contains("NaN or Infinity"), "{e}");
        let e = parse_line(r#"{"ok": false, "error": "ValueError: bad seed"}"#).unwrap_err();
        assert_eq!(e, "ValueError: bad seed");
        let long = "x".repeat(500) + "é";
        assert!(parse_line(&long).unwrap_err().ends_with('…'));
    }
}
