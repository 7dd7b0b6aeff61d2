//! The field's ε-networks (issue 39): the U-Net and the FiLM MLP against PyTorch on
//! committed vectors (`scripts/net_vectors.py`), their gradients against finite
//! differences, x₀-prediction, decay on Linear weights only, the settings' checks, and
//! checkpoints written before these settings existed.

mod common;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use uapa_core::policy::config::{BcConfig, DecayScope, Prediction, Sampler, UnetDims};
use uapa_core::policy::film_mlp::EpsFilmMlpConfig;
use uapa_core::policy::net::{EpsModel, EpsNet, EpsNetConfig, NetKind};
use uapa_core::policy::unet::EpsUnetConfig;

fn vals<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

fn golden() -> serde_json::Value {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/net_vectors.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

/// Replaces every float parameter, in visiting order, by the next of `params` (checking
/// its shape, which catches any difference of order or layout).
struct Load {
    params: std::vec::IntoIter<(String, Vec<usize>, Vec<f32>)>,
    loaded: usize,
}

impl ModuleMapper for Load {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (name, shape, v) = self.params.next().expect("as many parameters as PyTorch's");
        self.loaded += 1;
        param.map(|t| {
            assert_eq!(t.dims().to_vec(), shape, "parameter {name}");
            Tensor::from_data(TensorData::new(v, shape.clone()), &t.device())
        })
    }
}

fn load_torch(net: EpsNet, case: &serde_json::Value) -> EpsNet {
    let params: Vec<(String, Vec<usize>, Vec<f32>)> = case["params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let shape = p["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d.as_u64().unwrap() as usize)
                .collect();
            (
                p["name"].as_str().unwrap().into(),
                shape,
                floats(&p["values"]),
            )
        })
        .collect();
    let n = params.len();
    let mut load = Load {
        params: params.into_iter(),
        loaded: 0,
    };
    let net = net.map(&mut load);
    assert_eq!(load.loaded, n, "every PyTorch parameter has a place");
    net
}

fn check_against_torch(cfg: EpsNetConfig, case: &serde_json::Value, dims: &serde_json::Value) {
    let d = Device::flex();
    let u = |k: &str| dims[k].as_u64().unwrap() as usize;
    let (b, h, a, o, to) = (
        u("batch"),
        u("horizon"),
        u("act_dim"),
        u("obs_dim"),
        u("obs_steps"),
    );
    // Seeded (under the initialisation lock): an unseeded init would advance burn's RNG
    // while a test on another thread initialises its own seeded model.
    let net = load_torch(cfg.init_seeded(&d, 0), case);
    let noisy = Tensor::from_data(TensorData::new(floats(&case["noisy"]), [b, h, a]), &d);
    let cond = Tensor::from_data(TensorData::new(floats(&case["cond"]), [b, to, o]), &d);
    let t: Vec<usize> = case["t"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect();
    let got = vals(net.predict(noisy, &t, cond));
    let want = floats(&case["out"]);
    assert_eq!(got.len(), want.len());
    let scale = want.iter().map(|x| x.abs()).fold(0.0, f32::max);
    assert!(scale > 1e-2, "the vectors are not trivial");
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4 * scale.max(1.0),
            "element {i}: burn {g} vs PyTorch {w}"
        );
    }
}

#[test]
fn the_unet_computes_what_pytorch_computes() {
    let g = golden();
    let c = &g["unet"];
    let dims: Vec<usize> = c["dims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect();
    let cfg = EpsUnetConfig::new(2, 8, 3, 2, dims)
        .with_kernel(c["kernel"].as_u64().unwrap() as usize)
        .with_groups(c["groups"].as_u64().unwrap() as usize)
        .with_emb_dim(c["emb_dim"].as_u64().unwrap() as usize);
    assert!(cfg.problems().is_empty());
    check_against_torch(EpsNetConfig::Unet(cfg), c, &g["dims"]);
}

#[test]
fn the_film_mlp_computes_what_pytorch_computes() {
    let g = golden();
    let c = &g["film_mlp"];
    let cfg = EpsFilmMlpConfig::new(2, 8, 3, 2)
        .with_hidden(c["hidden"].as_u64().unwrap() as usize)
        .with_blocks(c["blocks"].as_u64().unwrap() as usize)
        .with_emb_dim(c["emb_dim"].as_u64().unwrap() as usize);
    check_against_torch(EpsNetConfig::FilmMlp(cfg), c, &g["dims"]);
}

/// Every float parameter, flattened in visiting order.
struct Flat(Vec<f32>);
impl ModuleVisitor for Flat {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.extend(param.val().into_data().iter::<f32>());
    }
}

/// Sets every float parameter from a flat vector in visiting order.
struct SetFlat<'a>(&'a [f32], usize);
impl ModuleMapper for SetFlat<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let off = &mut self.1;
        let all = self.0;
        param.map(|t| {
            let shape = t.dims();
            let n: usize = shape.iter().product();
            let v = all[*off..*off + n].to_vec();
            *off += n;
            Tensor::from_data(TensorData::new(v, shape), &t.device())
        })
    }
}

fn flat(net: &EpsNet) -> Vec<f32> {
    let mut f = Flat(Vec::new());
    net.visit(&mut f);
    f.0
}

/// ∂L/∂θ by autodiff against central differences, for a fixed weighted sum L of the
/// outputs, at coordinates spread over every parameter; and ∂L/∂x of the noisy input.
fn check_gradients(cfg: EpsNetConfig, h: usize, a: usize, o: usize) {
    let plain = Device::flex();
    let ad = Device::flex().autodiff();
    let net = cfg.init_seeded(&ad, 11);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
    let noisy = uapa_core::policy::diffusion::normal(&mut rng, [2, h, a], &plain);
    let cond = uapa_core::policy::diffusion::normal(&mut rng, [2, 2, o], &plain);
    let w = uapa_core::policy::diffusion::normal(&mut rng, [2, h, a], &plain);
    let t = [5usize, 70];
    let loss = |net: &EpsNet, x: Tensor<3>, dev: &Device| -> Tensor<1> {
        let c = Tensor::<3>::from_data(cond.to_data(), dev);
        let w = Tensor::<3>::from_data(w.to_data(), dev);
        (net.predict(x, &t, c) * w).sum()
    };
    let x = Tensor::<3>::from_data(noisy.to_data(), &ad).require_grad();
    let l = loss(&net, x.clone(), &ad);
    let grads = l.backward();
    let dx = vals(x.grad(&grads).unwrap());
    let g = GradientsParams::from_grads(grads, &net);
    let analytic = uapa_core::policy::shard::flat_grads(&net, &g);
    let frozen = net.valid();
    let base = flat(&frozen);
    assert_eq!(analytic.len(), base.len(), "every parameter has a gradient");
    let eval = |p: &[f32], x: Vec<f32>| -> f64 {
        let m = frozen.clone().map(&mut SetFlat(p, 0));
        let x = Tensor::<3>::from_data(TensorData::new(x, [2, h, a]), &plain);
        vals(loss(&m, x, &plain))[0] as f64
    };
    let step = 5e-3f32;
    let mut worst = 0.0f64;
    // ~40 coordinates spread over the whole parameter vector, plus the last one.
    let stride = (base.len() / 40).max(1);
    let mut coords: Vec<usize> = (0..base.len()).step_by(stride).collect();
    coords.push(base.len() - 1);
    let x0 = vals(noisy.clone());
    for &k in &coords {
        let (mut up, mut dn) = (base.clone(), base.clone());
        up[k] += step;
        dn[k] -= step;
        let fd = (eval(&up, x0.clone()) - eval(&dn, x0.clone())) / (2.0 * step as f64);
        let err = (fd - analytic[k] as f64).abs() / fd.abs().max(1.0);
        worst = worst.max(err);
        assert!(
            err < 3e-2,
            "parameter coordinate {k}: autodiff {} vs difference {fd}",
            analytic[k]
        );
    }
    for j in [0, h * a / 2, h * a * 2 - 1] {
        let (mut up, mut dn) = (x0.clone(), x0.clone());
        up[j] += step;
        dn[j] -= step;
        let fd = (eval(&base, up) - eval(&base, dn)) / (2.0 * step as f64);
        assert!(
            (fd - dx[j] as f64).abs() < 3e-2 * fd.abs().max(1.0),
            "input {j}: autodiff {} vs difference {fd}",
            dx[j]
        );
    }
    assert!(worst.is_finite());
}

#[test]
fn unet_gradients_pass_a_finite_difference_check() {
    check_gradients(
        EpsNetConfig::Unet(
            EpsUnetConfig::new(2, 8, 3, 2, vec![4, 8, 16])
                .with_groups(2)
                .with_emb_dim(8),
        ),
        8,
        2,
        3,
    );
}

#[test]
fn film_mlp_gradients_pass_a_finite_difference_check() {
    check_gradients(
        EpsNetConfig::FilmMlp(
            EpsFilmMlpConfig::new(2, 8, 3, 2)
                .with_hidden(16)
                .with_blocks(2)
                .with_emb_dim(8),
        ),
        8,
        2,
        3,
    );
}

fn small(net: NetKind) -> BcConfig {
    BcConfig::new()
        .with_net(net)
        .with_hidden(32)
        .with_layers(2)
        .with_unet_dims(UnetDims(vec![16, 32]))
        .with_groups(4)
        .with_step_emb(16)
        .with_batch(32)
        .with_steps(60)
        .with_warmup(5)
        .with_shards(1)
}

/// Both new nets, with either prediction and either sampler, learn the data's chunks: the
/// loss falls and a sampled chunk lies inside the actions' range.
#[test]
fn the_new_nets_train_with_either_prediction_and_sample_with_either_sampler() {
    use uapa_core::envs::datasets::DatasetKind;
    use uapa_core::policy::bc::Trainer;
    use uapa_core::policy::eval::ChunkPolicy;
    let store = common::hopper(DatasetKind::Medium, 1500, 42);
    for net in [NetKind::FilmMlp, NetKind::Unet] {
        for (prediction, sampler) in [
            (Prediction::Epsilon, Sampler::Ddpm),
            (Prediction::Sample, Sampler::Ddim),
        ] {
            let cfg = small(net)
                .with_prediction(prediction)
                .with_sampler(sampler)
                .with_diffusion_steps(20)
                .with_ddim_steps(5);
            assert!(cfg.problems().is_empty(), "{:?}", cfg.problems());
            let mut t = Trainer::new(&store, &cfg);
            let losses: Vec<f32> = (0..cfg.steps).map(|_| t.step()).collect();
            let first: f32 = losses[..10].iter().sum::<f32>() / 10.0;
            let last: f32 = losses[losses.len() - 10..].iter().sum::<f32>() / 10.0;
            assert!(
                last < 0.8 * first,
                "{net:?} {prediction:?}: loss {first} → {last}"
            );
            let p = t.finish();
            let cond = Tensor::<3>::zeros([3, cfg.obs_steps, store.obs_dim()], &Device::flex());
            let chunk = vals(p.sample_chunk(cond, 4));
            assert_eq!(chunk.len(), 3 * cfg.horizon * store.act_dim());
            assert!(chunk.iter().all(|v| v.is_finite() && v.abs() <= 1.0 + 1e-4));
        }
    }
}

/// `decay = "linear-weights"`: with a zero learning signal for nothing but the decay, the
/// Linear weight matrices shrink by exactly (1 − lr·wd) a step and nothing else moves by
/// decay; `all` shrinks every parameter (burn's AdamW).
#[test]
fn decay_on_linear_weights_touches_only_rank_two_parameters() {
    use uapa_core::envs::datasets::DatasetKind;
    use uapa_core::policy::bc::Trainer;
    let store = common::hopper(DatasetKind::Medium, 600, 1);
    // A learning rate so small the Adam update (≤ lr a coordinate) is negligible next to a
    // decay of 10 % a step (lr·wd = 0.1): the change is the decay's.
    let base = small(NetKind::Unet)
        .with_lr(1e-9)
        .with_warmup(0)
        .with_weight_decay(1e8)
        .with_steps(1000);
    for decay in [DecayScope::LinearWeights, DecayScope::All] {
        let cfg = base.clone().with_decay(decay);
        let mut t = Trainer::new(&store, &cfg);
        let before = shapes_and_values(&t.model);
        t.step();
        let after = shapes_and_values(&t.model);
        let f = 1.0 - 1e-9 * 1e8; // lr_at(step 0) = lr without warm-up
        for ((rank, b), (_, a)) in before.iter().zip(&after) {
            let decayed = decay == DecayScope::All || *rank == 2;
            for (x, y) in b.iter().zip(a) {
                let want = if decayed { x * f as f32 } else { *x };
                assert!(
                    (y - want).abs() <= 1e-6 + 1e-4 * x.abs(),
                    "{decay:?} rank {rank}: {x} → {y}, want {want}"
                );
            }
        }
        assert!(before.iter().any(|(r, _)| *r == 2) && before.iter().any(|(r, _)| *r != 2));
    }
}

struct Ranked(Vec<(usize, Vec<f32>)>);
impl ModuleVisitor for Ranked {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0
            .push((D, param.val().into_data().iter::<f32>().collect()));
    }
}

fn shapes_and_values(net: &EpsNet) -> Vec<(usize, Vec<f32>)> {
    let mut r = Ranked(Vec::new());
    net.visit(&mut r);
    r.0
}

/// With x₀-prediction the loss is ‖x₀ − x̂₀‖² and `AsEpsilon` turns x̂₀ into the ε that
/// reproduces x_t: x_t = √ᾱ x̂₀ + √(1 − ᾱ) ε̂, computed by hand.
#[test]
fn sample_prediction_is_seen_as_the_epsilon_that_reproduces_x_t() {
    use uapa_core::policy::diffusion::{eps_from_x0, AsEpsilon};
    use uapa_core::policy::Schedule;
    let d = Device::flex();
    let s = Schedule::squared_cosine(100);
    let cfg = EpsNetConfig::FilmMlp(
        EpsFilmMlpConfig::new(2, 4, 3, 2)
            .with_hidden(8)
            .with_emb_dim(8),
    );
    let net = cfg.init_seeded(&d, 2);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
    let xt = uapa_core::policy::diffusion::normal(&mut rng, [2, 4, 2], &d);
    let cond = uapa_core::policy::diffusion::normal(&mut rng, [2, 2, 3], &d);
    let t = [3usize, 80];
    let x0 = vals(net.predict(xt.clone(), &t, cond.clone()));
    let eps =
        vals(AsEpsilon::new(&net, &s, Prediction::Sample).predict(xt.clone(), &t, cond.clone()));
    let same = vals(AsEpsilon::new(&net, &s, Prediction::Epsilon).predict(xt.clone(), &t, cond));
    assert_eq!(same, x0, "ε-prediction passes the output through");
    let xv = vals(xt.clone());
    for (i, ((x, e), x0)) in xv.iter().zip(&eps).zip(&x0).enumerate() {
        let ab = s.alphas_cumprod[t[i / 8]];
        let back = ab.sqrt() * *x0 as f64 + (1.0 - ab).sqrt() * *e as f64;
        assert!((back - *x as f64).abs() < 1e-4, "{i}: {back} vs {x}");
    }
    let direct = vals(eps_from_x0(
        &s,
        xt,
        &t,
        Tensor::from_data(TensorData::new(x0, [2, 4, 2]), &d),
    ));
    assert_eq!(direct, eps);
}

/// The settings' checks: one message per broken rule, naming the key and what is allowed.
#[test]
fn settings_the_unet_cannot_build_are_refused_with_the_key() {
    let ok = BcConfig::new().with_net(NetKind::Unet);
    assert!(ok.problems().is_empty(), "{:?}", ok.problems());
    let cases: Vec<(BcConfig, &str)> = vec![
        (ok.clone().with_horizon(6), "`bc.horizon` = 6"),
        (ok.clone().with_groups(3), "`bc.groups` = 3 does not divide"),
        (ok.clone().with_kernel(4), "`bc.kernel` = 4"),
        (
            ok.clone().with_unet_dims(UnetDims(vec![])),
            "`bc.unet_dims`",
        ),
        (ok.clone().with_step_emb(3), "`bc.step_emb` = 3"),
        (
            ok.clone().with_dropout(0.3),
            "only the transformer has dropout",
        ),
        (ok.clone().with_act_steps(9), "`bc.act_steps` = 9"),
        (ok.clone().with_batch(0), "`bc.batch` = 0"),
        (ok.clone().with_lr(0.0), "`bc.lr` = 0"),
        (
            BcConfig::new().with_net(NetKind::Transformer).with_heads(3),
            "`bc.heads` = 3 must divide `bc.width` = 256",
        ),
    ];
    for (cfg, want) in cases {
        let p = cfg.problems();
        assert!(p.iter().any(|m| m.contains(want)), "{want}: got {p:?}");
    }
    let many = ok.with_horizon(6).with_kernel(4).with_batch(0).problems();
    assert_eq!(many.len(), 3, "every violation listed at once: {many:?}");
}

/// A config names a net, a U-Net size or a prediction uapa does not know: the error names
/// the values allowed.
#[test]
fn unknown_names_in_a_config_list_what_is_allowed() {
    use uapa_core::run::config::from_toml;
    let e = from_toml::<BcConfig>("net = \"resnet\"").unwrap_err();
    assert!(
        e.contains("resnet") && e.contains("film-mlp") && e.contains("unet"),
        "{e}"
    );
    let e = from_toml::<BcConfig>("unet_dims = \"huge\"").unwrap_err();
    assert!(e.contains("huge") && e.contains("field"), "{e}");
    let e = from_toml::<BcConfig>("prediction = \"v\"").unwrap_err();
    assert!(e.contains("epsilon") && e.contains("sample"), "{e}");
    let c: BcConfig = from_toml("net = \"unet\"\nunet_dims = \"field\"\ndropout = 0").unwrap();
    assert_eq!(c.unet_dims, UnetDims(vec![256, 512, 1024]));
    let c: BcConfig = from_toml("unet_dims = [32, 64]").unwrap();
    assert_eq!(c.unet_dims, UnetDims(vec![32, 64]));
}

/// A run directory written before these settings existed (its checkpoint description
/// lacks every new key) still loads, as the ε-prediction, DDIM, all-parameter-decay policy
/// it was.
#[test]
fn checkpoints_without_the_new_keys_keep_loading() {
    use uapa_core::envs::datasets::DatasetKind;
    use uapa_core::policy::bc::train_bc;
    use uapa_core::run::dir::RunDir;
    let store = common::hopper(DatasetKind::Medium, 400, 3);
    // The new keys at their defaults: what an old checkpoint means.
    let cfg = BcConfig::new()
        .with_hidden(32)
        .with_batch(32)
        .with_steps(3)
        .with_shards(1);
    let p = train_bc(&store, &cfg, |_, _| {});
    let dir = tempfile::tempdir().unwrap();
    let run = RunDir::create(dir.path()).unwrap();
    run.save_policy(&p).unwrap();
    let j = dir.path().join("checkpoints/final.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    let c = meta["config"].as_object_mut().unwrap();
    for k in [
        "unet_dims",
        "kernel",
        "groups",
        "step_emb",
        "prediction",
        "sampler",
        "dropout",
        "decay",
    ] {
        assert!(c.remove(k).is_some(), "{k} is written");
    }
    std::fs::write(&j, serde_json::to_vec(&meta).unwrap()).unwrap();
    let back = RunDir::open(dir.path()).unwrap().load_policy().unwrap();
    assert_eq!(back.config, cfg);
    assert_eq!(flat(&back.model), flat(&p.model));
}

/// Each new net is saved with its config and loaded back by the run directory with the
/// same outputs; a checkpoint whose weights are another net's is refused naming the file.
#[test]
fn new_nets_save_and_load_and_a_mismatched_checkpoint_is_refused() {
    use uapa_core::envs::datasets::DatasetKind;
    use uapa_core::policy::bc::train_bc;
    use uapa_core::run::dir::RunDir;
    let store = common::hopper(DatasetKind::Medium, 400, 3);
    let mut dirs = Vec::new();
    for net in [NetKind::FilmMlp, NetKind::Unet] {
        let cfg = small(net).with_steps(3);
        let p = train_bc(&store, &cfg, |_, _| {});
        let dir = tempfile::tempdir().unwrap();
        RunDir::create(dir.path()).unwrap().save_policy(&p).unwrap();
        let back = RunDir::open(dir.path()).unwrap().load_policy().unwrap();
        assert_eq!(back.config.net, net);
        assert_eq!(flat(&back.model), flat(&p.model));
        dirs.push(dir);
    }
    // The U-Net's description over the FiLM MLP's weights.
    std::fs::copy(
        dirs[1].path().join("checkpoints/final.json"),
        dirs[0].path().join("checkpoints/final.json"),
    )
    .unwrap();
    let e = RunDir::open(dirs[0].path())
        .unwrap()
        .load_policy()
        .unwrap_err()
        .to_string();
    assert!(e.contains("final.bpk") && e.contains("do not match"), "{e}");
}

/// Transformer dropout (`bc.dropout`): with one shard the per-step seeding makes a run
/// reproducible, the masks change the losses, and the finished (inference) policy applies
/// none: its chunks are a deterministic function of the weights.
#[test]
fn transformer_dropout_is_reproducible_with_one_shard() {
    use uapa_core::envs::datasets::DatasetKind;
    use uapa_core::policy::bc::Trainer;
    use uapa_core::policy::eval::ChunkPolicy;
    let store = common::hopper(DatasetKind::Medium, 600, 5);
    let cfg = small(NetKind::Transformer)
        .with_width(16)
        .with_heads(2)
        .with_tf_layers(1)
        .with_ff(32);
    let losses = |c: &BcConfig| {
        let mut t = Trainer::new(&store, c);
        let l: Vec<f32> = (0..6).map(|_| t.step()).collect();
        (l, t.finish())
    };
    let with = cfg.clone().with_dropout(0.3);
    assert!(with.problems().is_empty(), "{:?}", with.problems());
    let (a, pa) = losses(&with);
    let (b, _) = losses(&with);
    let (c, _) = losses(&cfg);
    assert_eq!(a, b, "the same seed, the same masks");
    assert_ne!(a, c, "dropout changes the training losses");
    let cond = Tensor::<3>::zeros([2, cfg.obs_steps, store.obs_dim()], &Device::flex());
    assert_eq!(
        vals(pa.sample_chunk(cond.clone(), 1)),
        vals(pa.sample_chunk(cond, 1)),
        "no dropout at inference"
    );
}
