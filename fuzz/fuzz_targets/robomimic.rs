//! Fuzzes the robomimic / robosuite-demo reader (all demos, and the `valid` filter) and
//! the validation after it: bytes written as an `.hdf5` file.
#![no_main]

mod common;

use uapa_core::io::{robomimic, validate};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::file("demo.hdf5", data);
    for filter_key in [None, Some("valid".to_string())] {
        let opts = robomimic::ReadOptions {
            obs_keys: None,
            filter_key,
        };
        if let Ok(d) = robomimic::read(&path, &opts) {
            let _ = validate::check_store(&d.store, &path);
        }
    }
});
