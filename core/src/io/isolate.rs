//! HDF5 files are read once in a child process before they are read here, so a file that
//! crashes or hangs libhdf5 gives an error instead of taking the process down.
//!
//! Why: fuzzing the D4RL and robomimic readers (`fuzz/README.md`) found malformed files on
//! which libhdf5 itself (1.10.8, Debian's; the hang also in 1.14.6, h5py's) reads past a heap
//! buffer (`H5MM_xstrdup`) or loops for ever in its global heap (`H5HG_read`, reading a
//! variable-length string attribute). Neither is in uapa's code, and a C library's crash or
//! endless loop cannot be caught in-process. A forked child runs the same read; if it dies
//! by a signal or outlives the time limit, the file is refused naming the signal or the
//! limit. Otherwise the parent reads the file itself (the child's result is not shipped
//! back, so the cost is a second read and a fork; `make bench` measures it on 1 M rows:
//! `load/d4rl_1m_transitions_isolated` beside the in-process `load/d4rl_1m_transitions`).
//! The child closes every inherited descriptor but 0–2 first: a copy of a descriptor another
//! thread is writing through would keep that file's HDF5 lock while the child lives. Between
//! the fork and that close (the child's first step, but a loaded machine may not run it at
//! once) such a lock can still be held: an open *with* HDF5 file locking by another thread
//! may then fail with EAGAIN. uapa's own reads open without locking ([`super::h5::open`]).
//!
//! `UAPA_HDF5_ISOLATE=0` reads in-process only; `UAPA_HDF5_TIMEOUT` (seconds) changes the
//! limit, by default 120 s plus 1 s per 10 MB of file.

use std::path::Path;
use std::time::{Duration, Instant};

use super::error::{ReadError, ReadResult};

/// The time limit for reading the file at `path` in the child.
pub fn time_limit(path: &Path) -> Duration {
    if let Some(s) = std::env::var("UAPA_HDF5_TIMEOUT")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
    {
        return Duration::from_secs_f64(s);
    }
    let len = std::fs::metadata(path).map_or(0, |m| m.len());
    Duration::from_secs(120 + len / 10_000_000)
}

/// True unless `UAPA_HDF5_ISOLATE=0`.
pub fn enabled() -> bool {
    std::env::var_os("UAPA_HDF5_ISOLATE").is_none_or(|v| v != "0")
}

/// Runs `read` in a forked child and waits up to `limit`: `Ok` when it returned (whatever it
/// returned, and also when it panicked: the caller's own read then shows the panic), an
/// error naming `path` when it died by a signal or ran out of time (the child is killed).
/// Where no child can be made, `Ok` (the caller reads in-process, as without isolation).
pub fn probe_with(path: &Path, limit: Duration, read: impl FnOnce()) -> ReadResult<()> {
    // Fork while holding the HDF5 library's (reentrant) lock, so no other thread holds it
    // in the child's copy of memory; the child, a copy of this thread, re-enters it for the
    // read and never releases it: releasing would hand the lock to a thread that waited for
    // it in the parent and does not exist in the child, and its next use would wait for ever.
    let pid = hdf5::sync::sync(|| {
        // SAFETY: fork() has no preconditions; the child only reads and _exits.
        let pid = unsafe { libc::fork() };
        if pid == 0 {
            // Close what the child inherited but standard input and output: a descriptor of a
            // file another thread is writing carries its HDF5 lock, and the copy held here
            // would make other opens of that file fail (EAGAIN) while the child lives.
            close_inherited();
            let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)).is_ok();
            // SAFETY: _exit ends the child at once, running no destructors or atexit
            // handlers of the parent's state it copied (nor the lock guard's release).
            unsafe { libc::_exit(if ok { 0 } else { 3 }) }
        }
        pid
    });
    if pid < 0 {
        return Ok(());
    }
    let start = Instant::now();
    let mut pause = Duration::from_millis(1);
    loop {
        let mut status = 0;
        // SAFETY: waits for our own child; status is a valid out-pointer.
        let r = unsafe { libc::waitpid(pid, &mut status, libc::WNOHANG) };
        if r == pid {
            if libc::WIFSIGNALED(status) {
                let sig = libc::WTERMSIG(status);
                return Err(ReadError::Open {
                    path: path.to_path_buf(),
                    reason: format!(
                        "the HDF5 library crashed reading it ({}) in a child process",
                        signal_name(sig)
                    ),
                    hint: "the file is corrupt (libhdf5 has known crashes on malformed files): download or write it again".into(),
                });
            }
            return Ok(());
        }
        if r < 0 {
            // Not our child any more (someone reaped it): nothing to judge by.
            return Ok(());
        }
        if start.elapsed() > limit {
            // SAFETY: our own child; killed and reaped.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
                libc::waitpid(pid, &mut status, 0);
            }
            return Err(ReadError::Open {
                path: path.to_path_buf(),
                reason: format!(
                    "the HDF5 library did not finish reading it within {:.1} s (a malformed file can make it loop for ever)",
                    limit.as_secs_f64()
                ),
                hint: "the file is probably corrupt; if it is only large on a slow disk, raise UAPA_HDF5_TIMEOUT (seconds)".into(),
            });
        }
        std::thread::sleep(pause);
        pause = (pause * 2).min(Duration::from_millis(20));
    }
}

/// [`probe_with`] at [`time_limit`], when [`enabled`].
pub fn probe(path: &Path, read: impl FnOnce()) -> ReadResult<()> {
    if enabled() {
        probe_with(path, time_limit(path), read)
    } else {
        Ok(())
    }
}

/// Closes every descriptor from 3 up (close_range(2), Linux 5.9; else one by one).
fn close_inherited() {
    // SAFETY: closing descriptors this process copied and does not use.
    unsafe {
        if libc::syscall(libc::SYS_close_range, 3u32, u32::MAX, 0u32) != 0 {
            let max = match libc::sysconf(libc::_SC_OPEN_MAX) {
                n if n > 0 => n.min(65536) as i32,
                _ => 1024,
            };
            for fd in 3..max {
                libc::close(fd);
            }
        }
    }
}

fn signal_name(sig: i32) -> String {
    let name = match sig {
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGBUS => "SIGBUS",
        libc::SIGABRT => "SIGABRT",
        libc::SIGFPE => "SIGFPE",
        libc::SIGILL => "SIGILL",
        libc::SIGKILL => "SIGKILL, out of memory?",
        _ => return format!("signal {sig}"),
    };
    format!("signal {sig}, {name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_that_returns_passes_and_one_that_crashes_or_hangs_is_named() {
        let p = Path::new("x.hdf5");
        assert!(probe_with(p, Duration::from_secs(30), || ()).is_ok());
        assert!(probe_with(p, Duration::from_secs(30), || panic!("in the child")).is_ok());
        // A raised SIGSEGV meets std's handler (it watches for stack overflows), which
        // returns; a real fault would fault again with the default action, as here.
        let e = probe_with(p, Duration::from_secs(30), || unsafe {
            libc::signal(libc::SIGSEGV, libc::SIG_DFL);
            libc::raise(libc::SIGSEGV);
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.hdf5") && e.contains("SIGSEGV"), "{e}");
        // glibc's heap checks end a process with abort().
        let e = probe_with(p, Duration::from_secs(30), || std::process::abort())
            .unwrap_err()
            .to_string();
        assert!(e.contains("SIGABRT"), "{e}");
        let t = Instant::now();
        let e = probe_with(p, Duration::from_millis(300), || {
            std::thread::sleep(Duration::from_secs(30))
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("within 0.3 s"), "{e}");
        assert!(t.elapsed() < Duration::from_secs(10));
    }
}
