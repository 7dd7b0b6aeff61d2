//! Fuzzes the parser of the environment workers' replies: the first line is a `make`
//! reply, each further line a `reset` or `step` reply of that task.
#![no_main]

use uapa_core::envs::reply;
use uapa_core::envs::worker::PROTOCOL;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut lines = text.lines();
    let Some(first) = lines.next() else {
        return;
    };
    let spec = match reply::parse_line(first).and_then(|v| reply::spec(&v, PROTOCOL)) {
        Ok(s) => s,
        Err(_) => reply::WorkerSpec::empty(),
    };
    for line in lines {
        if let Ok(v) = reply::parse_line(line) {
            let _ = reply::reset(&v, &spec);
            if let Ok(s) = reply::step(&v, &spec) {
                assert_eq!(s.obs.len(), spec.obs_dim());
                assert!(s.reward.is_finite() && s.obs.iter().all(|x| x.is_finite()));
            }
        }
    }
});
