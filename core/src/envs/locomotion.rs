//! HalfCheetah and Hopper with gymnasium's v5 semantics, on MuJoCo 3.17.
//!
//! Per step (as gymnasium's `MujocoEnv`): `ctrl = action`, `mj_step` `frame_skip` times,
//! then `mj_rnePostConstraint`. Rewards: forward velocity of the root x (before/after the
//! step, over dt = timestep · frame_skip) minus `ctrl_cost_weight · Σ a²`; Hopper adds the
//! healthy reward and terminates when unhealthy. Observations drop the root x; Hopper clips
//! velocities to ±10. Reset: `mj_resetData`, then qpos0 + U(−s, s) noise and qvel noise
//! (normal for HalfCheetah, uniform for Hopper), then `mj_forward`.
//!
//! Options beyond gymnasium: actions clipped to [−1, 1] before simulation and control cost
//! (D4RL's wrapper does this), and the v2/v4 Hopper rule that pays the healthy reward on the
//! terminating step too (D4RL's datasets were made with v2).

use std::sync::{Arc, Mutex, Once};

use mujoco_rs::prelude::*;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use super::{assets_dir, Env, EnvKind, Pose, Skeleton, Step};

/// Which healthy-reward rule Hopper follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HopperRule {
    /// gymnasium v5: healthy reward only while healthy (0 on the terminating step).
    V5,
    /// gym v2/v4 (D4RL): healthy reward on every step, the terminating one included.
    V2,
}

/// Settings of a locomotion environment (gymnasium's defaults unless changed).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LocomotionConfig {
    /// Which task.
    pub kind: EnvKind,
    /// Clip actions to [−1, 1] before use (D4RL's wrapper); off to match raw gymnasium.
    pub clip_actions: bool,
    /// Hopper's healthy-reward rule.
    pub hopper_rule: HopperRule,
    /// Steps per episode before a time-out.
    pub max_episode_steps: usize,
}

impl LocomotionConfig {
    /// gymnasium v5 defaults, with D4RL's action clipping.
    pub fn new(kind: EnvKind) -> Self {
        LocomotionConfig {
            kind,
            clip_actions: true,
            hopper_rule: HopperRule::V5,
            max_episode_steps: 1000,
        }
    }
}

pub use super::EnvError;

static LOG_HOOK: Once = Once::new();
static MUJOCO_MESSAGES: Mutex<Vec<String>> = Mutex::new(Vec::new());

fn on_mujoco_message(m: &mujoco_rs::wrappers::mj_logging::MjLogMessage) {
    let text = format!("{:?}: {:?} {:?}", m.level(), m.subject(), m.body());
    if std::env::var_os("UAPA_MUJOCO_LOG").is_some() {
        eprintln!("mujoco: {text}");
    }
    if let Ok(mut v) = MUJOCO_MESSAGES.lock() {
        if !v.contains(&text) && v.len() < 100 {
            v.push(text);
        }
    }
}

/// Routes MuJoCo's messages to uapa (kept in memory; printed when `UAPA_MUJOCO_LOG` is
/// set) so that MuJoCo never writes `MUJOCO_LOG.TXT` into the working folder.
pub fn install_log_hook() {
    LOG_HOOK.call_once(|| {
        // SAFETY: `Once` makes this the only call; it runs before this process loads a model
        // through uapa, and the handler only formats and stores text.
        unsafe { mujoco_rs::logging::set_log_handler(on_mujoco_message) };
    });
}

/// MuJoCo messages seen so far (distinct, at most 100).
pub fn mujoco_messages() -> Vec<String> {
    MUJOCO_MESSAGES
        .lock()
        .map(|v| v.clone())
        .unwrap_or_default()
}

/// A HalfCheetah or Hopper environment.
pub struct Locomotion {
    cfg: LocomotionConfig,
    data: MjData<Arc<MjModel>>,
    frame_skip: usize,
    dt: f64,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    nu: usize,
}

impl Locomotion {
    /// Loads the task's model from [`assets_dir`].
    pub fn new(cfg: LocomotionConfig) -> Result<Self, EnvError> {
        install_log_hook();
        let Some(xml) = cfg.kind.xml_file() else {
            return Err(EnvError::Unsupported(format!(
                "{} is not a locomotion task (it runs in a Python worker)",
                cfg.kind.d4rl_name()
            )));
        };
        let path = assets_dir().join(xml);
        let model = MjModel::from_xml(&path).map_err(|e| EnvError::Model {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let model = Arc::new(model);
        let frame_skip = match cfg.kind {
            EnvKind::HalfCheetah => 5,
            _ => 4,
        };
        // Python: `self.model.opt.timestep * self.frame_skip`.
        let dt = model.opt().timestep * frame_skip as f64;
        let data = MjData::new(model.clone());
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        let nu = model.ffi().nu as usize;
        Ok(Locomotion {
            cfg,
            data,
            frame_skip,
            dt,
            init_qpos,
            init_qvel,
            nu,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LocomotionConfig {
        &self.cfg
    }

    /// Seconds of simulated time per step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Generalised positions.
    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    /// Generalised velocities.
    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// Resets the simulation and sets the state, as gymnasium's `reset` + `set_state`.
    pub fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        self.obs()
    }

    fn obs(&self) -> Vec<f64> {
        let q = self.data.qpos();
        let v = self.data.qvel();
        let mut o = Vec::with_capacity(q.len() - 1 + v.len());
        o.extend_from_slice(&q[1..]);
        match self.cfg.kind {
            EnvKind::HalfCheetah => o.extend_from_slice(v),
            _ => o.extend(v.iter().map(|x| x.clamp(-10.0, 10.0))),
        }
        o
    }

    /// gymnasium Hopper's `is_healthy`.
    fn hopper_healthy(&self) -> bool {
        let q = self.data.qpos();
        let v = self.data.qvel();
        let (z, angle) = (q[1], q[2]);
        let state_ok = q[2..]
            .iter()
            .chain(v.iter())
            .all(|&x| -100.0 < x && x < 100.0);
        state_ok && 0.7 < z && z < f64::INFINITY && -0.2 < angle && angle < 0.2
    }
}

impl Locomotion {
    /// Starts an episode from gymnasium's reset distribution (infallible, unlike the
    /// [`Env`] method it backs).
    pub fn reset(&mut self, rng: &mut dyn Rng) -> Vec<f64> {
        let (scale, normal_qvel) = match self.cfg.kind {
            EnvKind::HalfCheetah => (0.1, true),
            _ => (5e-3, false),
        };
        let qpos: Vec<f64> = self
            .init_qpos
            .iter()
            .map(|&q| q + rng.random_range(-scale..scale))
            .collect();
        let qvel: Vec<f64> = self
            .init_qvel
            .iter()
            .map(|&v| {
                if normal_qvel {
                    let z: f64 = StandardNormal.sample(rng);
                    v + scale * z
                } else {
                    v + rng.random_range(-scale..scale)
                }
            })
            .collect();
        self.reset_to(&qpos, &qvel)
    }

    /// Applies `action` (infallible, unlike the [`Env`] method it backs).
    pub fn step(&mut self, action: &[f64]) -> Step {
        let a: Vec<f64> = if self.cfg.clip_actions {
            action.iter().map(|x| x.clamp(-1.0, 1.0)).collect()
        } else {
            action.to_vec()
        };
        let x_before = self.data.qpos()[0];
        self.data.ctrl_mut().copy_from_slice(&a);
        for _ in 0..self.frame_skip {
            self.data.step();
        }
        self.data.rne_post_constraint();
        let x_after = self.data.qpos()[0];
        let x_velocity = (x_after - x_before) / self.dt;
        // numpy sums fewer than 8 elements left to right.
        let sq: f64 = a.iter().fold(0.0, |s, x| s + x * x);
        let obs = self.obs();
        match self.cfg.kind {
            EnvKind::HalfCheetah => Step {
                obs,
                reward: 1.0 * x_velocity - 0.1 * sq,
                terminated: false,
                tasks_done: None,
            },
            _ => {
                let healthy = self.hopper_healthy();
                let healthy_reward = match self.cfg.hopper_rule {
                    HopperRule::V5 => (healthy as u8 as f64) * 1.0,
                    HopperRule::V2 => 1.0,
                };
                let rewards = 1.0 * x_velocity + healthy_reward;
                Step {
                    obs,
                    reward: rewards - 1e-3 * sq,
                    terminated: !healthy,
                    tasks_done: None,
                }
            }
        }
    }
}

impl Env for Locomotion {
    fn obs_dim(&self) -> usize {
        self.init_qpos.len() - 1 + self.init_qvel.len()
    }

    fn act_dim(&self) -> usize {
        self.nu
    }

    fn max_episode_steps(&self) -> usize {
        self.cfg.max_episode_steps
    }

    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>, EnvError> {
        Ok(Locomotion::reset(self, rng))
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        Ok(Locomotion::step(self, action))
    }

    fn state(&self) -> Vec<f64> {
        let mut s = self.data.qpos().to_vec();
        s.extend_from_slice(self.data.qvel());
        s
    }

    fn skeleton(&self) -> Option<Skeleton> {
        let m = self.data.model();
        let name = |t, i| m.id_to_name(t, i).unwrap_or_default().to_string();
        let nbody = m.ffi().nbody as usize;
        let bodies = (0..nbody)
            .map(|i| match name(MjtObjBase::mjOBJ_BODY, i) {
                n if n.is_empty() => format!("body{i}"),
                n => n,
            })
            .collect();
        let parents = m.body_parentid().iter().map(|&p| p as usize).collect();
        let joints = self
            .joint_qpos()
            .iter()
            .map(|&(j, _)| name(MjtObjBase::mjOBJ_JOINT, j))
            .collect();
        Some(Skeleton {
            bodies,
            parents,
            joints,
        })
    }

    fn pose(&self) -> Option<Pose> {
        let q = self.data.qpos();
        Some(Pose {
            bodies: self.data.xpos().to_vec(),
            joints: self.joint_qpos().iter().map(|&(_, a)| q[a]).collect(),
        })
    }
}

impl Locomotion {
    /// (joint id, qpos address) of every hinge and slide joint.
    fn joint_qpos(&self) -> Vec<(usize, usize)> {
        let m = self.data.model();
        m.jnt_type()
            .iter()
            .zip(m.jnt_qposadr())
            .enumerate()
            .filter(|(_, (t, _))| matches!(t, MjtJoint::mjJNT_HINGE | MjtJoint::mjJNT_SLIDE))
            .map(|(j, (_, &a))| (j, a as usize))
            .collect()
    }
}
