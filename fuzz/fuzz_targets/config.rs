//! Fuzzes the TOML config readers: a train config, an experiment config (and its grid of
//! cells), and the partial `bc` / `align` tables laid over their defaults.
#![no_main]

mod common;

use uapa_core::align::method::AlignConfig;
use uapa_core::policy::config::BcConfig;
use uapa_core::run::config::from_toml;
use uapa_core::run::experiment::ExperimentConfig;
use uapa_core::run::pipeline::TrainConfig;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::file("config.toml", data);
    let _ = TrainConfig::from_file(&path);
    if let Ok(cfg) = ExperimentConfig::from_file(&path) {
        let _ = cfg.cells();
    }
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = from_toml::<BcConfig>(text);
        let _ = from_toml::<AlignConfig>(text);
    }
});
