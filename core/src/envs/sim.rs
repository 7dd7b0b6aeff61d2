//! MuJoCo, through `mujoco-rs` (MuJoCo 3.17, library installed by `make`).
//!
//! This module holds the link to the simulator; the locomotion environments build on it.

use mujoco_rs::prelude::*;

/// Version string of the MuJoCo library this process linked (e.g. `3.17.0`).
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}

/// Compiles an MJCF model from text and steps it `steps` times from its initial state;
/// returns the simulated time and the first generalised coordinate. Used as a smoke test of
/// the MuJoCo installation (`uapa inspect --version` style checks and the test suite).
pub fn step_model(xml: &str, steps: usize) -> Result<(f64, f64), String> {
    let model = MjModel::from_xml_string(xml).map_err(|e| e.to_string())?;
    let mut data = MjData::new(&model);
    for _ in 0..steps {
        data.step();
    }
    let q0 = data.qpos().first().copied().unwrap_or(f64::NAN);
    Ok((data.time(), q0))
}

#[cfg(test)]
mod tests {
    use super::*;

    const FALLING_BALL: &str = r#"<mujoco>
  <option timestep="0.01" gravity="0 0 -10"/>
  <worldbody>
    <body pos="0 0 10"><joint type="slide" axis="0 0 1"/><geom size=".1" mass="1"/></body>
  </worldbody>
</mujoco>"#;

    #[test]
    fn links_mujoco_3_17() {
        assert_eq!(mujoco_version(), "3.17.0");
    }

    #[test]
    fn free_fall_matches_semi_implicit_euler() {
        // Semi-implicit Euler with h = 0.01, g = 10: after n steps, z = -g h^2 n(n+1)/2.
        let (t, z) = step_model(FALLING_BALL, 100).unwrap();
        assert!((t - 1.0).abs() < 1e-9, "time {t}");
        let want = -10.0 * 0.01f64.powi(2) * (100.0 * 101.0) / 2.0;
        assert!((z - want).abs() < 1e-9, "z {z} want {want}");
    }
}
