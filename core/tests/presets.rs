//! Every committed preset is a config uapa accepts: `presets/bc-*.toml` as BC settings, the
//! others as train configs and, when they hold a grid (`methods`), as experiment configs (the
//! same checks `uapa train` / `uapa experiment` run before anything starts).

use std::path::Path;

use uapa_core::policy::config::BcConfig;
use uapa_core::run::experiment::ExperimentConfig;
use uapa_core::run::pipeline::TrainConfig;

#[test]
fn every_preset_parses_and_passes_its_checks() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../presets");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        seen += 1;
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(&p).unwrap();
        if name.starts_with("bc-") {
            // As `uapa bc --config` reads it: missing fields take their defaults.
            uapa_core::run::config::from_toml::<BcConfig>(&text)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            continue;
        }
        TrainConfig::from_file(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        let table: toml::Table = toml::from_str(&text).unwrap();
        if table.contains_key("methods") {
            ExperimentConfig::from_file(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
    assert!(seen >= 12, "only {seen} presets found in {}", dir.display());
}
