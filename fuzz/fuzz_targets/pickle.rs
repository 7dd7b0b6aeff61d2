//! Fuzzes the restricted pickle reader: any byte string must give a value or an error,
//! never a panic, hang or unbounded allocation.
#![no_main]

// The reader depends only on std and thiserror, so it is compiled here on its own rather
// than pulling in uapa-core's HDF5, polars and MuJoCo dependencies.
#[path = "../../core/src/io/pickle.rs"]
#[allow(dead_code)]
mod pickle;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = pickle::read(data);
});
