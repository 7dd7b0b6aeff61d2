//! Manipulation tasks in Python worker processes (robosuite, gymnasium-robotics).
//!
//! These simulators exist only in Python, so each environment is one child process running
//! the worker script `core/python/env_worker.py` (compiled into this library and passed to
//! the interpreter with `-c`). The two sides exchange one JSON object per line; the protocol
//! (version [`PROTOCOL`]) is documented in `docs/formats/env-worker.md`. Many workers are stepped in
//! parallel through [`Env::step_start`] / [`Env::step_finish`] (see [`super::step_all`]).
//!
//! A worker that exits, answers with an error or stays silent longer than the time-out
//! becomes an [`EnvError`] naming the task, the process and the reset seed of its episode;
//! a silent one is killed. The interpreter is `$UAPA_MANIP_PYTHON`, else the project's
//! `.deps/venv-manip` (made by `make setup-manip`).

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::{json, Value};

use super::{Env, EnvError, EnvKind, Step};

/// Version of the line protocol spoken with the worker script.
pub const PROTOCOL: u32 = 1;

/// The worker script, as committed.
pub const SCRIPT: &str = include_str!("../../python/env_worker.py");

/// Lines of a worker's standard error kept for error messages.
const STDERR_LINES: usize = 12;

/// How to start workers for a task.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerOptions {
    /// Which task.
    pub kind: EnvKind,
    /// Episode length in steps (the worker never ends an episode itself).
    pub horizon: usize,
    /// The Python interpreter.
    pub python: PathBuf,
    /// Longest wait for one reply (starting a worker included).
    pub timeout: Duration,
}

impl WorkerOptions {
    /// The task's horizon ([`EnvKind::horizon`]), the interpreter from `$UAPA_MANIP_PYTHON`
    /// or `.deps/venv-manip`, and a time-out of `$UAPA_WORKER_TIMEOUT` seconds (default 120).
    pub fn new(kind: EnvKind) -> Self {
        let python = std::env::var_os("UAPA_MANIP_PYTHON")
            .map(PathBuf::from)
            .unwrap_or_else(default_python);
        let secs = std::env::var("UAPA_WORKER_TIMEOUT")
            .ok()
            .and_then(|s| s.parse::<u64>().ok())
            .unwrap_or(120);
        WorkerOptions {
            kind,
            horizon: kind.horizon(),
            python,
            timeout: Duration::from_secs(secs.max(1)),
        }
    }
}

/// `.deps/venv-manip/bin/python` in this checkout.
pub fn default_python() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.deps/venv-manip/bin/python")
}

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
    /// Width of the simulator state ([`Env::state`]).
    pub state_dim: usize,
    /// The environment's construction arguments, in robomimic's `env_args` form.
    pub env_args: Value,
    /// MuJoCo body names (world first) and parent bodies, for recordings.
    pub bodies: Vec<String>,
    /// Parent of each body.
    pub parents: Vec<usize>,
}

/// One manipulation environment in a Python worker process.
pub struct WorkerEnv {
    opts: WorkerOptions,
    child: Child,
    stdin: Option<ChildStdin>,
    replies: Receiver<String>,
    stderr: Arc<Mutex<VecDeque<String>>>,
    spec: WorkerSpec,
    seed: Option<u64>,
    state: Vec<f64>,
    xpos: Vec<[f64; 3]>,
    in_flight: bool,
}

impl std::fmt::Debug for WorkerEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorkerEnv")
            .field("task", &self.opts.kind)
            .field("pid", &self.child.id())
            .field("seed", &self.seed)
            .finish()
    }
}

impl WorkerEnv {
    /// Starts one worker and waits until its environment is built.
    pub fn spawn(opts: &WorkerOptions) -> Result<WorkerEnv, EnvError> {
        Ok(Self::spawn_many(opts, 1)?.remove(0))
    }

    /// Starts `n` workers at once (they build their environments in parallel).
    pub fn spawn_many(opts: &WorkerOptions, n: usize) -> Result<Vec<WorkerEnv>, EnvError> {
        let mut started = Vec::with_capacity(n);
        for _ in 0..n {
            let mut w = Self::start(opts)?;
            w.send(
                "make",
                &json!({"op": "make", "protocol": PROTOCOL, "env": opts.kind.d4rl_name(),
                        "horizon": opts.horizon}),
            )?;
            started.push(w);
        }
        let mut out = Vec::with_capacity(n);
        for mut w in started {
            let rep = w.receive("make")?;
            w.spec = parse_spec(&rep).map_err(|reason| w.failure("make", reason))?;
            out.push(w);
        }
        Ok(out)
    }

    fn start(opts: &WorkerOptions) -> Result<WorkerEnv, EnvError> {
        let start_err = |reason: String| EnvError::WorkerStart {
            env: opts.kind.d4rl_name().into(),
            python: opts.python.display().to_string(),
            reason,
        };
        if !opts.kind.is_manipulation() {
            return Err(start_err("not a manipulation task".into()));
        }
        let mut child = Command::new(&opts.python)
            .args(["-u", "-c", SCRIPT])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| start_err(e.to_string()))?;
        let stdout = child.stdout.take().expect("piped stdout");
        let stderr = child.stderr.take().expect("piped stderr");
        let (tx, rx) = mpsc::channel();
        // Readers run on their own threads so that a silent worker can be timed out.
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let tail2 = tail.clone();
        let echo = std::env::var_os("UAPA_WORKER_LOG").is_some();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                if echo {
                    eprintln!("worker: {line}");
                }
                if let Ok(mut t) = tail2.lock() {
                    if t.len() == STDERR_LINES {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            }
        });
        Ok(WorkerEnv {
            opts: opts.clone(),
            stdin: child.stdin.take(),
            child,
            replies: rx,
            stderr: tail,
            spec: WorkerSpec {
                obs_keys: Vec::new(),
                act_dim: 0,
                tasks: 1,
                state_dim: 0,
                env_args: Value::Null,
                bodies: Vec::new(),
                parents: Vec::new(),
            },
            seed: None,
            state: Vec::new(),
            xpos: Vec::new(),
            in_flight: false,
        })
    }

    /// What the worker reported about its task.
    pub fn spec(&self) -> &WorkerSpec {
        &self.spec
    }

    /// Changes the longest wait for one reply from now on.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.opts.timeout = timeout;
    }

    /// The worker's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Reset seed of the current episode.
    pub fn seed(&self) -> Option<u64> {
        self.seed
    }

    /// Starts an episode with this exact seed (what [`Env::reset`] does with a seed drawn
    /// from its RNG).
    pub fn reset_seed(&mut self, seed: u64) -> Result<Vec<f64>, EnvError> {
        self.seed = Some(seed);
        self.send("reset", &json!({"op": "reset", "seed": seed}))?;
        let rep = self.receive("reset")?;
        self.state = floats(&rep, "state").map_err(|r| self.failure("reset", r))?;
        self.xpos = positions(&rep);
        floats(&rep, "obs").map_err(|r| self.failure("reset", r))
    }

    /// Kills the process (for tests of the error path, and on drop).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    fn seed_text(&self) -> String {
        self.seed.map_or("none".into(), |s| s.to_string())
    }

    fn stderr_tail(&self) -> String {
        let t = self.stderr.lock().map(|t| t.clone()).unwrap_or_default();
        if t.is_empty() {
            String::new()
        } else {
            let lines: Vec<String> = t.into_iter().collect();
            format!(
                "\n  worker stderr (last lines):\n    {}",
                lines.join("\n    ")
            )
        }
    }

    fn failure(&self, op: &str, reason: String) -> EnvError {
        EnvError::Worker {
            env: self.opts.kind.d4rl_name().into(),
            seed: self.seed_text(),
            detail: format!(
                "pid {}, during `{op}`: {reason}{}",
                self.child.id(),
                self.stderr_tail()
            ),
        }
    }

    /// Why the process is gone (its exit status), after giving its stderr a moment.
    fn death(&mut self, op: &str) -> EnvError {
        std::thread::sleep(Duration::from_millis(100));
        let status = match self.child.try_wait() {
            Ok(Some(s)) => format!("the process exited ({s})"),
            _ => "the process closed its output".into(),
        };
        self.failure(op, status)
    }

    fn send(&mut self, op: &str, req: &Value) -> Result<(), EnvError> {
        let mut line = req.to_string();
        line.push('\n');
        let ok = match self.stdin.as_mut() {
            Some(s) => s.write_all(line.as_bytes()).and_then(|_| s.flush()).is_ok(),
            None => false,
        };
        if ok {
            Ok(())
        } else {
            Err(self.death(op))
        }
    }

    fn receive(&mut self, op: &str) -> Result<Value, EnvError> {
        let line = match self.replies.recv_timeout(self.opts.timeout) {
            Ok(l) => l,
            Err(RecvTimeoutError::Timeout) => {
                self.kill();
                return Err(EnvError::Hang {
                    env: self.opts.kind.d4rl_name().into(),
                    seed: self.seed_text(),
                    what: format!("`{op}` (pid {})", self.child.id()),
                    secs: self.opts.timeout.as_secs(),
                });
            }
            Err(RecvTimeoutError::Disconnected) => return Err(self.death(op)),
        };
        let v: Value = serde_json::from_str(&line)
            .map_err(|e| self.failure(op, format!("reply is not JSON ({e}): {line:.200}")))?;
        if v.get("ok") == Some(&Value::Bool(true)) {
            Ok(v)
        } else {
            let msg = v
                .get("error")
                .and_then(Value::as_str)
                .unwrap_or("reply without `ok`")
                .to_string();
            Err(self.failure(op, msg))
        }
    }

    fn parse_step(&mut self, rep: &Value) -> Result<Step, EnvError> {
        let obs = floats(rep, "obs").map_err(|r| self.failure("step", r))?;
        self.state = floats(rep, "state").map_err(|r| self.failure("step", r))?;
        self.xpos = positions(rep);
        let reward = rep.get("reward").and_then(Value::as_f64);
        let terminated = rep.get("terminated").and_then(Value::as_bool);
        let done = rep.get("tasks_done").and_then(Value::as_u64);
        match (reward, terminated, done) {
            (Some(reward), Some(terminated), Some(done)) if obs.len() == self.obs_dim() => {
                Ok(Step {
                    obs,
                    reward,
                    terminated,
                    tasks_done: Some(done as u32),
                })
            }
            _ => Err(self.failure(
                "step",
                format!(
                    "reply lacks reward/terminated/tasks_done or has {} observation values, expected {}",
                    obs.len(),
                    self.obs_dim()
                ),
            )),
        }
    }
}

fn floats(v: &Value, key: &str) -> Result<Vec<f64>, String> {
    v.get(key)
        .and_then(Value::as_array)
        .and_then(|a| a.iter().map(Value::as_f64).collect::<Option<Vec<f64>>>())
        .ok_or_else(|| format!("reply has no number array `{key}`"))
}

/// Body positions (`xpos`, flattened nbody × 3); empty when the reply has none.
fn positions(v: &Value) -> Vec<[f64; 3]> {
    floats(v, "xpos")
        .unwrap_or_default()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

fn parse_spec(v: &Value) -> Result<WorkerSpec, String> {
    let protocol = v.get("protocol").and_then(Value::as_u64);
    if protocol != Some(PROTOCOL as u64) {
        return Err(format!(
            "worker speaks protocol {protocol:?}, this library {PROTOCOL}"
        ));
    }
    let obs_keys = v
        .get("obs_keys")
        .and_then(Value::as_array)
        .and_then(|a| {
            a.iter()
                .map(|kv| {
                    Some((
                        kv.get(0)?.as_str()?.to_string(),
                        kv.get(1)?.as_u64()? as usize,
                    ))
                })
                .collect::<Option<Vec<_>>>()
        })
        .ok_or("`make` reply has no `obs_keys` list of [name, width]")?;
    let num = |k: &str| {
        v.get(k)
            .and_then(Value::as_u64)
            .ok_or(format!("`make` reply has no integer `{k}`"))
    };
    Ok(WorkerSpec {
        obs_keys,
        act_dim: num("act_dim")? as usize,
        tasks: num("tasks")? as u32,
        state_dim: num("state_dim")? as usize,
        env_args: v.get("env_args").cloned().unwrap_or(Value::Null),
        bodies: v
            .get("bodies")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default(),
        parents: v
            .get("parents")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_u64().map(|p| p as usize))
                    .collect()
            })
            .unwrap_or_default(),
    })
}

impl Env for WorkerEnv {
    fn obs_dim(&self) -> usize {
        self.spec.obs_keys.iter().map(|k| k.1).sum()
    }

    fn act_dim(&self) -> usize {
        self.spec.act_dim
    }

    fn max_episode_steps(&self) -> usize {
        self.opts.horizon
    }

    fn tasks(&self) -> Option<u32> {
        Some(self.spec.tasks)
    }

    /// Draws a 32-bit seed (numpy's seed range) from `rng` and resets with it.
    fn reset(&mut self, rng: &mut dyn rand::Rng) -> Result<Vec<f64>, EnvError> {
        let seed = rng.next_u32() as u64;
        self.reset_seed(seed)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        match self.step_start(action)? {
            Some(s) => Ok(s),
            None => self.step_finish(),
        }
    }

    fn step_start(&mut self, action: &[f64]) -> Result<Option<Step>, EnvError> {
        if action.len() != self.act_dim() {
            return Err(self.failure(
                "step",
                format!(
                    "action has {} values, the task takes {}",
                    action.len(),
                    self.act_dim()
                ),
            ));
        }
        self.send("step", &json!({"op": "step", "action": action}))?;
        self.in_flight = true;
        Ok(None)
    }

    fn step_finish(&mut self) -> Result<Step, EnvError> {
        if !std::mem::take(&mut self.in_flight) {
            return Err(self.failure("step", "no step in flight".into()));
        }
        let rep = self.receive("step")?;
        self.parse_step(&rep)
    }

    fn state(&self) -> Vec<f64> {
        self.state.clone()
    }

    /// The model's bodies (no joint traces: the arm's joints are many and the bodies show them).
    fn skeleton(&self) -> Option<super::Skeleton> {
        (!self.spec.bodies.is_empty() && self.spec.bodies.len() == self.spec.parents.len()).then(
            || super::Skeleton {
                bodies: self.spec.bodies.clone(),
                parents: self.spec.parents.clone(),
                joints: Vec::new(),
            },
        )
    }

    fn pose(&self) -> Option<super::Pose> {
        (self.xpos.len() == self.spec.bodies.len() && !self.xpos.is_empty()).then(|| super::Pose {
            bodies: self.xpos.clone(),
            joints: Vec::new(),
        })
    }
}

impl Drop for WorkerEnv {
    fn drop(&mut self) {
        // A worker must never outlive its environment; it holds no files, so it is simply
        // killed (closing stdin first, which alone would end it at its next read).
        drop(self.stdin.take());
        self.kill();
    }
}
