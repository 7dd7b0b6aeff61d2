//! Drives the real `uapa tui` binary in a real terminal (tmux): open → sort → select a pair
//! → quit, reading the screen with `capture-pane` after every step.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;

use common::bin;

fn uapa(args: &[&str]) {
    let o = Command::new(bin()).args(args).output().expect("uapa runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A tmux server of its own (own socket), killed on drop.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> String {
        let o = Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("tmux is installed (make setup installs it)");
        assert!(
            o.status.success(),
            "tmux {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    fn screen(&self) -> String {
        self.cmd(&["capture-pane", "-p", "-t", "t"])
    }

    /// Waits until the screen contains `what` (the UI redraws asynchronously).
    fn wait_for(&self, what: &str) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if s.contains(what) {
                return s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "the screen never showed {what:?}; it shows:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn keys(&self, keys: &[&str]) {
        for k in keys {
            self.cmd(&["send-keys", "-t", "t", k]);
            // Separate key presses (an Esc followed at once by a key reads as Alt-key).
            std::thread::sleep(Duration::from_millis(60));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .output();
    }
}

fn wait_file(p: &Path) -> String {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(30) {
        if let Ok(s) = std::fs::read_to_string(p) {
            if !s.is_empty() {
                return s;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("{} was never written: the TUI did not exit", p.display());
}

#[test]
fn open_sort_select_pair_quit_in_a_real_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("hopper.hdf5");
    let prefs = dir.path().join("hopper.prefs.json");
    let (ds_s, prefs_s) = (ds.to_str().unwrap(), prefs.to_str().unwrap());
    uapa(&[
        "datasets", "generate", "hopper", "--kind", "medium", "--steps", "3000", "--seed", "3",
        "--out", ds_s,
    ]);
    uapa(&[
        "label",
        ds_s,
        "--groups",
        "2",
        "--rounds",
        "2",
        "--pairs",
        "40",
        "--segment-len",
        "20",
        "--noise",
        "none,reversal:0.3:0.5",
        "-o",
        prefs_s,
    ]);
    let exit = dir.path().join("exit");
    let tmux = Tmux {
        socket: format!("uapa-test-{}", std::process::id()),
    };
    let cmd = format!(
        "{} tui {prefs_s} {ds_s}; echo \"exit=$?\" > {}; sleep 30",
        bin().display(),
        exit.display()
    );
    tmux.cmd(&[
        "new-session",
        "-d",
        "-s",
        "t",
        "-x",
        "100",
        "-y",
        "30",
        &cmd,
    ]);
    // Open: the trajectories of the generated dataset with their posteriors.
    let s = tmux.wait_for("Trajectories ");
    assert!(s.contains("mean") && s.contains("pdf"), "{s}");
    // Sort: s three times is by mean, descending.
    tmux.keys(&["s", "s", "s"]);
    let s = tmux.wait_for("mean▼");
    assert!(s.contains("sorted by mean descending"), "{s}");
    let means: Vec<f64> = s
        .lines()
        .filter(|l| l.starts_with("│") && l.contains('–'))
        .filter_map(|l| l.split_whitespace().nth(3)?.parse().ok())
        .collect();
    assert!(means.len() > 5, "{s}");
    assert!(
        means.windows(2).all(|w| w[0] >= w[1]),
        "not sorted: {means:?}\n{s}"
    );
    // Select a pair: Pairs screen, third row, open its detail.
    tmux.keys(&["Tab"]);
    tmux.wait_for("Pairs 40 of 40");
    tmux.keys(&["Down", "Down", "Enter"]);
    let s = tmux.wait_for("pair 2: votes");
    assert!(
        // Hopper data: the observation rows carry gymnasium's documented names.
        s.contains("1 · left") && s.contains("2 · right") && s.contains("rootz[ 0]"),
        "{s}"
    );
    // Resize is redrawn, then quit restores the terminal.
    tmux.cmd(&["resize-window", "-t", "t", "-x", "80", "-y", "24"]);
    tmux.wait_for("Pairs 40 of 40 · row 3");
    tmux.keys(&["q"]);
    assert_eq!(wait_file(&exit).trim(), "exit=0");
    let s = tmux.screen();
    assert!(
        !s.contains("Trajectories │"),
        "the alternate screen was left:\n{s}"
    );
}
