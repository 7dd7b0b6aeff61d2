//! Fuzzes the D4RL reader and the validation every computing command applies: bytes
//! written as an `.hdf5` file, read, checked for non-finite values and consistency, and
//! summarised as `uapa inspect` does.
#![no_main]

mod common;

use uapa_core::io::{d4rl, inspect, validate};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::file("data.hdf5", data);
    if let Ok(store) = d4rl::read(&path, &d4rl::ReadOptions::default()) {
        let _ = validate::check_store(&store, &path);
    }
    let _ = inspect::inspect(&path);
});
