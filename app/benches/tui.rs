//! One TUI frame with 1 M trajectories loaded (goal: < 16 ms, i.e. 60 frames/s), while
//! scrolling: each iteration moves the selection one row and draws the whole frame on
//! ratatui's `TestBackend` (the drawing work without the terminal's own output). Also the
//! cost of re-sorting the 1 M rows, which happens on `s`, not per frame.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use uapa::tui::action::{Action, Screen};
use uapa::tui::app::App;
use uapa::tui::data::{TrajRows, Workspace};
use uapa::tui::keys::KeyMap;
use uapa::tui::ui;
use uapa_core::diagnostics::posteriors::TrajectoryPosterior;
use uapa_core::diagnostics::BetaPosterior;

/// 1 M trajectories with deterministic pseudo-random Beta posteriors and returns.
fn rows(n: usize) -> TrajRows {
    let mut x: u64 = 42;
    let mut next = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 33) as f64 / (1u64 << 31) as f64
    };
    let ps: Vec<TrajectoryPosterior> = (0..n)
        .map(|e| {
            let (a, b) = (1.0 + 60.0 * next(), 1.0 + 60.0 * next());
            TrajectoryPosterior {
                episode: e,
                name: None,
                ret: Some(3000.0 * next()),
                segments: 4,
                won: a - 1.0,
                lost: b - 1.0,
                posterior: BetaPosterior::new(a, b).unwrap(),
            }
        })
        .collect();
    TrajRows::from_trajectories(&ps, 0.95, "synthetic-1m.hdf5")
}

fn bench(c: &mut Criterion) {
    let ws = Workspace {
        title: "synthetic-1m.hdf5".into(),
        rows: rows(1_000_000),
        ..Default::default()
    };
    let mut app = App::new(ws, KeyMap::default(), None);
    app.update(Action::Show(Screen::Trajectories));
    let mut g = c.benchmark_group("tui");
    for (w, h) in [(80u16, 24u16), (200, 60)] {
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        term.draw(|f| ui::draw(f, &app)).unwrap();
        g.bench_function(format!("frame_1m_trajectories_{w}x{h}"), |b| {
            b.iter(|| {
                app.update(Action::Move(1));
                term.draw(|f| ui::draw(f, black_box(&app))).unwrap();
            })
        });
    }
    g.sample_size(10);
    g.bench_function("sort_1m_trajectories", |b| {
        b.iter(|| app.update(Action::SortNext));
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
