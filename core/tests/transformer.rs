//! The transformer ε-net: documented shapes, causal attention over action tokens and Chi et
//! al.'s memory mask (action token t sees the step token and observations 0 … t).

use burn::tensor::{Device, Tensor, TensorData};
use uapa_core::policy::transformer::{memory_mask, EpsTransformer, EpsTransformerConfig};

fn net() -> EpsTransformer {
    let cfg = EpsTransformerConfig::new(2, 6, 3, 3)
        .with_width(32)
        .with_heads(4)
        .with_layers(2)
        .with_ff(64);
    uapa_core::policy::layers::init_seeded(&Device::flex(), 5, || cfg.init(&Device::flex()))
}

fn run(m: &EpsTransformer, noisy: &[f32], cond: &[f32]) -> Vec<f32> {
    let d = Device::flex();
    let x = Tensor::from_data(TensorData::new(noisy.to_vec(), [1, 6, 2]), &d);
    let c = Tensor::from_data(TensorData::new(cond.to_vec(), [1, 3, 3]), &d);
    let y = m.forward(x, &[40], c);
    assert_eq!(y.dims(), [1, 6, 2]);
    y.into_data().try_to_vec::<f32>().unwrap()
}

fn token(v: &[f32], t: usize) -> &[f32] {
    &v[t * 2..t * 2 + 2]
}

fn close(a: &[f32], b: &[f32]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
}

#[test]
fn memory_mask_follows_chi_et_al() {
    let m = memory_mask(1, 3, 2, &Device::flex())
        .into_data()
        .try_to_vec::<bool>()
        .unwrap();
    // Rows: action tokens 0, 1, 2; columns: step, obs 0, obs 1 (true = blocked).
    assert_eq!(
        m,
        vec![false, false, true, false, false, false, false, false, false]
    );
}

#[test]
fn later_actions_do_not_reach_earlier_tokens() {
    let m = net();
    let noisy: Vec<f32> = (0..12).map(|i| (i as f32 * 0.37).sin()).collect();
    let cond: Vec<f32> = (0..9).map(|i| (i as f32 * 0.71).cos()).collect();
    let base = run(&m, &noisy, &cond);
    let mut poked = noisy.clone();
    poked[4 * 2] += 0.9; // action token 4
    let out = run(&m, &poked, &cond);
    for t in 0..4 {
        assert!(
            close(token(&out, t), token(&base, t)),
            "token {t} saw token 4"
        );
    }
    assert!(
        !close(token(&out, 4), token(&base, 4)),
        "token 4 ignores its own input"
    );
}

#[test]
fn observations_reach_tokens_per_the_memory_mask() {
    let m = net();
    let noisy: Vec<f32> = (0..12).map(|i| (i as f32 * 0.37).sin()).collect();
    let cond: Vec<f32> = (0..9).map(|i| (i as f32 * 0.71).cos()).collect();
    let base = run(&m, &noisy, &cond);
    let mut poked = cond.clone();
    poked[2 * 3] += 0.9; // observation 2 (memory token 3): seen from action token 2 on
    let out = run(&m, &noisy, &poked);
    for t in 0..2 {
        assert!(
            close(token(&out, t), token(&base, t)),
            "token {t} saw observation 2"
        );
    }
    assert!(!close(token(&out, 2), token(&base, 2)));
}
