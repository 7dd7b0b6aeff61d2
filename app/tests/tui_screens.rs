//! Snapshot tests of every TUI screen on ratatui's `TestBackend`, driven by the same
//! actions keys produce. The data is small and built here, so every number on screen is
//! reproducible; the snapshots live in `tests/snapshots/` (review changes with
//! `cargo insta review`, or `INSTA_UPDATE=always` then `git diff`).

use std::path::Path;
use std::sync::Arc;

use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::Terminal;
use uapa::tui::action::{Action, PromptKind, Screen};
use uapa::tui::app::App;
use uapa::tui::data::{RunView, Workspace};
use uapa::tui::keys::KeyMap;
use uapa::tui::ui;
use uapa_core::data::prefs::{Group, GroupKind, IndexSpace, Segment, Vote};
use uapa_core::data::store::{Matrix, TrajectoryStore};
use uapa_core::diagnostics::Options;
use uapa_core::labels::session::LabelSession;
use uapa_core::run::dir::{Metric, RunDir, Status};
use uapa_core::PreferenceSet;

/// 6 episodes × 40 rows, obs 3 (sin/cos waves with the episode's phase), act 2, reward
/// growing with the episode index so returns differ.
fn store() -> TrajectoryStore {
    let (ne, len) = (6, 40);
    let n = ne * len;
    let mut obs = Vec::with_capacity(n * 3);
    let mut act = Vec::with_capacity(n * 2);
    let mut rew = Vec::with_capacity(n);
    let mut term = vec![false; n];
    for e in 0..ne {
        for t in 0..len {
            let x = t as f32 / 6.0 + e as f32;
            obs.extend([x.sin(), x.cos(), t as f32 / len as f32]);
            act.extend([(2.0 * x).sin(), ((e + t) % 5) as f32 / 5.0]);
            rew.push(0.1 * (e as f32 + 1.0) + 0.01 * t as f32);
        }
        term[e * len + len - 1] = true;
    }
    let timeouts = vec![false; n];
    let episodes = TrajectoryStore::episodes_from_flags(&term, &timeouts, Some(&rew));
    TrajectoryStore {
        observations: Matrix::new(n, 3, obs).unwrap(),
        actions: Matrix::new(n, 2, act).unwrap(),
        rewards: Some(rew),
        terminals: term,
        timeouts,
        episodes,
        ..Default::default()
    }
}

/// Two groups (crowd: human, 3 voters; teacher: scripted), two rounds, 6 pairs of
/// 10-row segments; pair 2 flips between rounds, pair 4 has ties, the crowd contradicts
/// the teacher on pair 5.
fn set() -> PreferenceSet {
    let mut s = PreferenceSet::new(Some("toy".into()), IndexSpace::Raw);
    let group = |name: &str, kind| Group {
        name: name.into(),
        kind,
        sources: vec![],
        note: String::new(),
    };
    let crowd = s.add_group(group("crowd", GroupKind::Human)).unwrap();
    let teacher = s.add_group(group("teacher", GroupKind::Scripted)).unwrap();
    let seg = |e: u64, o: u64| Segment {
        start: e * 40 + o,
        len: 10,
    };
    let pairs = [
        (seg(5, 0), seg(0, 0)),
        (seg(4, 10), seg(1, 5)),
        (seg(3, 0), seg(2, 20)),
        (seg(2, 0), seg(1, 20)),
        (seg(0, 20), seg(0, 25)),
        (seg(1, 0), seg(5, 20)),
    ];
    // (first, second, tie) of the crowd and the teacher's vote, per round.
    let crowd_votes = [
        [(3, 0, 0), (3, 0, 0)],
        [(2, 1, 0), (3, 0, 0)],
        [(2, 1, 0), (0, 3, 0)],
        [(1, 1, 1), (2, 0, 1)],
        [(0, 0, 3), (1, 0, 2)],
        [(3, 0, 0), (3, 0, 0)],
    ];
    let teacher_votes = [
        Vote::First,
        Vote::First,
        Vote::First,
        Vote::First,
        Vote::Tie,
        Vote::Second,
    ];
    for (i, &(a, b)) in pairs.iter().enumerate() {
        for round in 0..2u16 {
            let (f, se, t) = crowd_votes[i][round as usize];
            for (v, n) in [(Vote::First, f), (Vote::Second, se), (Vote::Tie, t)] {
                if n > 0 {
                    s.add_vote(a, b, crowd, round, v, n).unwrap();
                }
            }
            s.add_vote(a, b, teacher, round, teacher_votes[i], 1)
                .unwrap();
        }
    }
    s
}

/// A run directory as `uapa train` leaves it after two of three rounds.
fn run_dir(dir: &Path) {
    let run = RunDir::create(dir).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        "rounds = 3\n[run]\nversion = 1\n[align]\nmethod = \"diff-uapa\"\nsteps = 20\n",
    )
    .unwrap();
    for step in 0..40usize {
        let x = step as f64;
        run.append_metric(&Metric {
            step,
            round: step / 20,
            loss: 0.7 - 0.01 * x + 0.02 * (x / 3.0).sin(),
            lr: 1e-4,
            steps_per_s: 10.0,
            terms: [
                ("mle".to_string(), 0.69 - 0.005 * x),
                ("prior".to_string(), -0.2 - 0.004 * x),
            ]
            .into_iter()
            // The instruments' gradient norms, measured on some steps only.
            .chain(
                (step % 25 == 0)
                    .then(|| {
                        [
                            ("grad_norm_mle".to_string(), 0.5 + 0.01 * x),
                            ("grad_norm_prior".to_string(), 6.0),
                            ("grad_norm_bc".to_string(), 0.0),
                        ]
                    })
                    .into_iter()
                    .flatten(),
            )
            .collect(),
        })
        .unwrap();
    }
    run.write_status(&Status {
        phase: "align".into(),
        step: 40,
        of: 60,
        finished: false,
    })
    .unwrap();
    for (r, (mean, std)) in [(310.5, 20.25), (342.0, 18.5)].iter().enumerate() {
        let d = dir.join(format!("rounds/r{r}"));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(
            d.join("eval.json"),
            format!(
                r#"{{"returns":[],"mean":{mean},"std":{std},"normalised":{}}}"#,
                mean / 30.0
            ),
        )
        .unwrap();
        std::fs::write(
            d.join("segments.csv"),
            "segment,start,len,alpha,beta,advantage\n",
        )
        .unwrap();
        // Round instruments for the first round only: the second shows dashes.
        if r == 0 {
            std::fs::write(
                d.join("quality.json"),
                r#"{"flip_rate":0.1,"prior_vs_next_share":null,"prior_vs_return":0.62,"prior_strength_mean":17.5,"prior_strength_sd":2.0,"advantage_vs_return":-0.05,"abar_exact":0.1,"abar_running":0.12,"bc_loss_policy":0.0712,"bc_loss_reference":0.0655,"bc_loss_held_out":true}"#,
            )
            .unwrap();
        }
        std::fs::write(
            d.join("pairs.csv"),
            "pair,first,second,y,margin,contradicts\n0,0,1,1,1.25,false\n2,4,5,0.5,-0.5,true\n5,10,11,0.25,0.75,true\n",
        )
        .unwrap();
    }
    std::fs::write(dir.join("results.json"), r#"{"reference_return": 300.0}"#).unwrap();
}

struct Fixture {
    app: App,
    _dir: tempfile::TempDir,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let opts = Options::default();
    let mut ws = Workspace::new(
        Some(set()),
        Some(Arc::new(store())),
        // In memory only: no file (reports would read it), so the source shows `dataset`.
        None,
        opts,
    )
    .unwrap();
    ws.title = "toy.prefs.json · toy.hdf5 · run-toy".into();
    let rd = dir.path().join("run-toy");
    run_dir(&rd);
    let mut view = RunView::new(&rd);
    let margins = view.refresh().unwrap();
    ws.set_margins(&margins);
    ws.run = Some(view);
    let path = dir.path().join("mine.prefs.json");
    let s = ws.set.clone().unwrap();
    s.save(&path).unwrap();
    let queue = ws
        .report
        .as_ref()
        .unwrap()
        .queries
        .iter()
        .map(|q| q.pair)
        .collect();
    let session = LabelSession::open(&path, s, "me", 1, queue).unwrap();
    Fixture {
        app: App::new(ws, KeyMap::default(), Some(session)),
        _dir: dir,
    }
}

fn render(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| ui::draw(f, app)).unwrap();
    t.backend().to_string()
}

fn key(app: &mut App, code: KeyCode) {
    let a = app
        .on_key(&KeyEvent::new(code, KeyModifiers::NONE))
        .unwrap_or_else(|| panic!("{code:?} is bound"));
    app.update(a);
}

#[test]
fn trajectories_screen_sorted_by_mean() {
    let mut f = fixture();
    let app = &mut f.app;
    insta::assert_snapshot!("trajectories", render(app, 80, 24));
    // s: by α, s again: by β, s: by mean (descending).
    for _ in 0..3 {
        key(app, KeyCode::Char('s'));
    }
    assert_eq!(app.trajectories.view.sort, Some((3, true)));
    key(app, KeyCode::Down);
    insta::assert_snapshot!("trajectories_by_mean_tall", render(app, 100, 32));
}

#[test]
fn pairs_screen_and_detail() {
    let mut f = fixture();
    let app = &mut f.app;
    key(app, KeyCode::Tab);
    assert_eq!(app.screen, Screen::Pairs);
    insta::assert_snapshot!("pairs", render(app, 80, 24));
    key(app, KeyCode::Down);
    key(app, KeyCode::Down);
    key(app, KeyCode::Enter);
    assert!(app.pairs.detail);
    insta::assert_snapshot!("pair_detail", render(app, 80, 24));
    key(app, KeyCode::Char(']'));
    insta::assert_snapshot!("pair_detail_large", render(app, 140, 44));
    key(app, KeyCode::Esc);
    assert!(!app.pairs.detail);
}

#[test]
fn filter_prompt_and_result() {
    let mut f = fixture();
    let app = &mut f.app;
    key(app, KeyCode::Tab);
    key(app, KeyCode::Char('/'));
    for c in "flags~ suspect".chars().skip(7) {
        key(app, KeyCode::Char(c));
    }
    insta::assert_snapshot!("filter_prompt", render(app, 80, 24));
    key(app, KeyCode::Enter);
    let n = app.pairs.view.order.len();
    assert!(n < 6, "the filter keeps only flagged pairs, kept {n}");
    assert_eq!(app.status, format!("{n} rows match"));
    insta::assert_snapshot!("filtered_pairs", render(app, 80, 24));
}

#[test]
fn groups_and_training_screens() {
    let mut f = fixture();
    let app = &mut f.app;
    app.update(Action::Show(Screen::Groups));
    insta::assert_snapshot!("groups", render(app, 80, 24));
    app.update(Action::Show(Screen::Training));
    insta::assert_snapshot!("training", render(app, 80, 24));
    insta::assert_snapshot!("training_large", render(app, 140, 40));
}

/// A BC run followed while it writes its learning curve (`uapa bc --eval-every`): the
/// training screen draws success against steps and lists the points, newest first.
#[test]
fn training_screen_draws_a_bc_learning_curve() {
    use uapa_core::policy::curve::CurvePoint;
    let mut f = fixture();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bc-can");
    let run = RunDir::create(&dir).unwrap();
    for step in (0..300).step_by(10) {
        run.append_metric(&Metric {
            step,
            round: 0,
            loss: 1.0 / (1.0 + step as f64 / 50.0),
            lr: 1e-3,
            steps_per_s: 20.0,
            terms: Default::default(),
        })
        .unwrap();
    }
    run.write_status(&Status {
        phase: "train".into(),
        step: 300,
        of: 400,
        finished: false,
    })
    .unwrap();
    let mut text = String::new();
    for (k, success) in [(100, 0.12), (200, 0.3), (300, 0.42)] {
        let p = CurvePoint {
            step: k,
            train_wall_s: k as f64 * 0.05,
            train_cpu_s: k as f64 * 0.1,
            episodes: 50,
            success: Some(success),
            at_least: Vec::new(),
            mean_return: 100.0 * success,
            std_return: 10.0,
            normalised: 100.0 * success,
            loss: 0.05 + 10.0 / k as f64,
            loss_on: "held-out".into(),
        };
        text.push_str(&serde_json::to_string(&p).unwrap());
        text.push('\n');
    }
    std::fs::write(dir.join("curve.jsonl"), text).unwrap();
    let mut view = RunView::new(&dir);
    view.refresh();
    assert_eq!(view.curve.len(), 3);
    f.app.ws.run = Some(view);
    f.app.update(Action::Show(Screen::Training));
    let screen = render(&f.app, 100, 30);
    assert!(
        screen.contains("learning curve: success % per step"),
        "{screen}"
    );
    assert!(screen.contains("42.0"), "{screen}");
    insta::assert_snapshot!("training_bc_curve", screen);
}

#[test]
fn label_screen_votes_update_posteriors_and_file() {
    let mut f = fixture();
    let app = &mut f.app;
    app.update(Action::Show(Screen::Label));
    insta::assert_snapshot!("label", render(app, 80, 24));
    let pair = app.label.session.as_ref().unwrap().current().unwrap();
    let before = app.ws.pairs.p_first[pair as usize];
    key(app, KeyCode::Char('2'));
    let after = app.ws.pairs.p_first[pair as usize];
    assert!(
        after < before,
        "a vote for the second segment lowers P(a≻b): {before} → {after}"
    );
    insta::assert_snapshot!("label_after_vote", render(app, 80, 24));
    let path = app.label.session.as_ref().unwrap().path().to_path_buf();
    let on_disk = PreferenceSet::load(&path).unwrap();
    let me = on_disk.group_id("me").unwrap();
    assert_eq!(on_disk.votes_of(pair, me, 1).unwrap().second, 1);
    key(app, KeyCode::Char('u'));
    let on_disk = PreferenceSet::load(&path).unwrap();
    assert!(
        on_disk.votes_of(pair, me, 1).is_none(),
        "undo removed the vote from the file"
    );
    assert_eq!(app.ws.pairs.p_first[pair as usize], before);
}

#[test]
fn help_overlay_lists_every_key() {
    let mut f = fixture();
    let app = &mut f.app;
    key(app, KeyCode::Char('?'));
    let screen = render(app, 80, 24);
    for (_, _, _, text) in uapa::tui::keys::Cmd::TABLE {
        assert!(screen.contains(text), "help lacks `{text}`");
    }
    insta::assert_snapshot!("help", screen);
    key(app, KeyCode::Char('x'));
    assert!(!app.help, "any key closes the help");
}

#[test]
fn export_writes_the_filtered_rows() {
    let mut f = fixture();
    let out = f._dir.path().join("sel.csv");
    let app = &mut f.app;
    app.update(Action::Prompt(PromptKind::Search));
    app.update(Action::Backspace);
    for c in "mean>0.5".chars() {
        app.update(Action::Input(c));
    }
    app.update(Action::Submit);
    let n = app.trajectories.view.order.len();
    app.update(Action::Prompt(PromptKind::Export));
    let p = app.prompt.as_mut().unwrap();
    p.text = out.display().to_string();
    app.update(Action::Submit);
    assert!(
        app.status.starts_with(&format!("wrote {n} rows")),
        "{}",
        app.status
    );
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().count(), n + 1);
    assert!(text.starts_with("id,alpha,beta,mean,var,lo,hi,n,return,source"));
}

#[test]
fn unreadable_input_is_a_clear_error() {
    let d = tempfile::tempdir().unwrap();
    let bad = d.path().join("broken.json");
    std::fs::write(&bad, "{ not json").unwrap();
    let args = uapa::tui::TuiArgs {
        inputs: vec![bad.clone()],
        dataset: None,
        save: None,
        group: "tui".into(),
        round: None,
        keys: None,
        mass: 0.95,
    };
    let e = format!("{:#}", uapa::tui::prepare(&args).err().expect("fails"));
    assert!(e.contains("broken.json"), "{e}");
}

#[test]
fn save_never_overwrites_a_set_that_was_not_opened() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a.prefs.json"), d.path().join("b.prefs.json"));
    set().save(&a).unwrap();
    set().save(&b).unwrap();
    let args = |save: &Path| uapa::tui::TuiArgs {
        inputs: vec![a.clone()],
        dataset: None,
        save: Some(save.to_path_buf()),
        group: "me".into(),
        round: None,
        keys: None,
        mass: 0.95,
    };
    let e = format!(
        "{:#}",
        uapa::tui::prepare(&args(&b)).err().expect("refused")
    );
    assert!(
        e.contains("b.prefs.json exists but is not among the inputs"),
        "{e}"
    );
    // A new file is fine, and labelling is then enabled.
    let app = uapa::tui::prepare(&args(&d.path().join("new.json"))).unwrap();
    assert!(app.label.session.is_some());
}

#[test]
fn report_of_the_filtered_pairs() {
    let mut f = fixture();
    let out = f._dir.path().join("report-sel");
    let app = &mut f.app;
    app.update(Action::Show(Screen::Pairs));
    app.update(Action::Prompt(PromptKind::Search));
    for c in "suspect".chars() {
        app.update(Action::Input(c));
    }
    app.update(Action::Submit);
    let chosen: Vec<u32> = app.selected_pairs();
    assert_eq!(chosen.len(), app.pairs.view.order.len());
    app.update(Action::Prompt(PromptKind::Report));
    app.prompt.as_mut().unwrap().text = out.display().to_string();
    app.update(Action::Submit);
    assert!(app.status.starts_with("report written"), "{}", app.status);
    assert!(out.join("index.html").exists() && out.join("report.md").exists());
    let sub = PreferenceSet::load(&out.join("selection.prefs.json")).unwrap();
    assert_eq!(sub.pairs.len(), chosen.len());
}

#[test]
fn observation_columns_are_labelled_by_their_robomimic_keys() {
    let mut f = fixture();
    let app = &mut f.app;
    let mut st = store();
    st.obs_keys = vec![("object".into(), 1), ("robot0_eef_pos".into(), 2)];
    app.ws.store = Some(Arc::new(st));
    key(app, KeyCode::Tab);
    key(app, KeyCode::Enter);
    assert!(app.pairs.detail);
    let out = render(app, 140, 44);
    assert!(out.contains("object[0]"), "{out}");
    assert!(!out.contains("obs[ 0]"), "{out}");
}

#[test]
fn locomotion_observation_columns_are_labelled_by_their_documented_names() {
    let mut f = fixture();
    let app = &mut f.app;
    let mut st = store();
    // Hopper's 11 observation dimensions, the task known from the dataset's name.
    let n = st.observations.rows;
    let wide: Vec<f32> = (0..n * 11)
        .map(|i| ((i % 11) as f32 + i as f32 / 97.0).sin())
        .collect();
    st.observations = Matrix::new(n, 11, wide).unwrap();
    st.metadata
        .insert("name".into(), "hopper-medium-replay-v2".into());
    app.ws.store = Some(Arc::new(st));
    key(app, KeyCode::Tab);
    key(app, KeyCode::Enter);
    assert!(app.pairs.detail);
    let out = render(app, 140, 44);
    assert!(out.contains("rootz[ 0]"), "{out}");
    assert!(!out.contains("obs[ 0]"), "{out}");
}
