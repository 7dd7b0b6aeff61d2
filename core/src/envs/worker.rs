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

use super::reply;
pub use super::reply::WorkerSpec;
use super::{Env, EnvError, EnvKind, Step};

/// Version of the line protocol spoken with the worker script.
pub const PROTOCOL: u32 = 2;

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
            w.spec = reply::spec(&rep, PROTOCOL).map_err(|reason| w.failure("make", reason))?;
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
            spec: WorkerSpec::empty(),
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
        let r = reply::reset(&rep, &self.spec).map_err(|r| self.failure("reset", r))?;
        self.state = r.state;
        self.xpos = r.xpos;
        Ok(r.obs)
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
        reply::parse_line(&line).map_err(|reason| self.failure(op, reason))
    }

    fn parse_step(&mut self, rep: &Value) -> Result<Step, EnvError> {
        let r = reply::step(rep, &self.spec).map_err(|r| self.failure("step", r))?;
        self.state = r.state;
        self.xpos = r.xpos;
        Ok(Step {
            obs: r.obs,
            reward: r.reward,
            terminated: r.terminated,
            tasks_done: Some(r.tasks_done),
        })
    }
}

impl Env for WorkerEnv {
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim()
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
