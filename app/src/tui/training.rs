//! The training screen: the followed run's progress, loss terms, and its evaluations as
//! live charts: per round for an alignment run, the learning curve (`curve.jsonl`) for a BC
//! run with `--eval-every`.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::widgets::{Block, Dataset, Gauge, GraphType, Paragraph, Row};
use ratatui::Frame;

use super::action::Action;
use super::data::Workspace;
use super::draw::{bounds, line_chart, num, COLORS};
use super::screens::{titled, Component};
use uapa_core::policy::curve::CurvePoint;

/// The followed run: progress, loss terms and evaluation returns as live charts.
#[derive(Debug, Default)]
pub struct Training;

impl Component for Training {
    fn update(&mut self, _a: &Action, _ws: &Workspace) -> Option<String> {
        None
    }

    fn draw(&self, f: &mut Frame, area: Rect, ws: &Workspace) {
        let Some(run) = &ws.run else {
            f.render_widget(
                Paragraph::new(
                    "No run directory open. Follow a run while it trains:\n\n  uapa train --config presets/quick.toml --out runs/quick &\n  uapa tui runs/quick",
                )
                .block(Block::bordered().title(" Training ")),
                area,
            );
            return;
        };
        let [head, charts, table] = Layout::vertical([
            Constraint::Length(3),
            Constraint::Min(8),
            Constraint::Length((run.evals.len().max(run.curve.len()) as u16 + 3).clamp(4, 9)),
        ])
        .areas(area);
        let (step, of, phase) = run
            .status
            .as_ref()
            .map_or((0, 0, "waiting"), |s| (s.step, s.of, s.phase.as_str()));
        let round = run.metrics.last().map_or(0, |m| m.round);
        let rounds = run.inputs.rounds.map_or("?".into(), |r| r.to_string());
        // A BC run (no method) has no rounds.
        let label = match run.inputs.method.as_deref() {
            Some(m) => format!(
                "{m} · {phase} · round {} of {rounds} · step {step} of {of}",
                round + 1
            ),
            None => format!("bc · {phase} · step {step} of {of}"),
        };
        f.render_widget(
            Gauge::default()
                .block(Block::bordered().title(format!(
                    " run {} ",
                    run.dir.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned())
                )))
                .gauge_style(Style::new().fg(Color::Green))
                .ratio(if of > 0 {
                    (step as f64 / of as f64).clamp(0.0, 1.0)
                } else {
                    0.0
                })
                .label(label),
            head,
        );
        let [loss, ret] =
            Layout::horizontal([Constraint::Percentage(60), Constraint::Percentage(40)])
                .areas(charts);
        let mut names: Vec<String> = vec!["loss".into()];
        for m in &run.metrics {
            for k in m.terms.keys() {
                if matches!(k.as_str(), "mle" | "prior" | "bc") && !names.contains(k) {
                    names.push(k.clone());
                }
            }
        }
        let pts: Vec<Vec<(f64, f64)>> = names
            .iter()
            .map(|n| {
                run.metrics
                    .iter()
                    .filter_map(|m| {
                        let v = if n == "loss" {
                            Some(m.loss)
                        } else {
                            m.terms.get(n).copied()
                        };
                        v.map(|v| (m.step as f64, v))
                    })
                    .collect()
            })
            .collect();
        let xb = match (run.metrics.first(), run.metrics.last()) {
            (Some(a), Some(b)) if b.step > a.step => [a.step as f64, b.step as f64],
            _ => [0.0, 1.0],
        };
        let yb = bounds(pts.iter().flatten().map(|p| p.1));
        let data = names
            .iter()
            .zip(&pts)
            .enumerate()
            .map(|(i, (n, p))| {
                Dataset::default()
                    .name(n.clone())
                    .marker(Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(Style::new().fg(COLORS[i % COLORS.len()]))
                    .data(p)
            })
            .collect();
        // The latest measured gradient norms on θ (issue 21's instruments): which term
        // drives the update.
        let title = match run
            .metrics
            .iter()
            .rev()
            .find(|m| m.terms.contains_key("grad_norm_mle"))
        {
            Some(m) => {
                let g = |k: &str| m.terms.get(k).copied().unwrap_or(f64::NAN);
                format!(
                    " loss terms · ‖∇θ‖ mle {} prior {} bc {} ",
                    num(g("grad_norm_mle"), 2),
                    num(g("grad_norm_prior"), 2),
                    num(g("grad_norm_bc"), 2),
                )
            }
            None => " loss terms per step ".to_string(),
        };
        line_chart(f, loss, &title, data, xb, yb, "step");
        if run.curve.is_empty() {
            round_chart(f, ret, run);
        } else {
            curve_chart(f, ret, &run.curve);
            curve_table(f, table, &run.curve);
            return;
        }
        let rows: Vec<Row> = run
            .evals
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let q = run.quality.get(i);
                let opt = |x: Option<f64>, f: &dyn Fn(f64) -> String| x.map_or("—".into(), f);
                Row::new(vec![
                    (i + 1).to_string(),
                    format!("{:.1} ± {:.1}", e.mean, e.std),
                    e.score().map_or("—".into(), |x| format!("{x:.1}")),
                    opt(q.and_then(|q| q.flip_rate), &|x| {
                        format!("{:.1}", 100.0 * x)
                    }),
                    opt(q.and_then(|q| q.prior_vs_return), &|x| format!("{x:+.2}")),
                    opt(q.and_then(|q| q.advantage_vs_return), &|x| {
                        format!("{x:+.2}")
                    }),
                    opt(
                        q.and_then(|q| Some(q.bc_loss_policy? - q.bc_loss_reference?)),
                        &|x| format!("{x:+.4}"),
                    ),
                ])
            })
            .collect();
        // Manipulation runs report success rates, as the paper's Table 1.
        let heading = uapa_core::run::follow::score_heading(&run.evals);
        f.render_widget(
            titled(
                rows,
                &[6, 18, 10, 7, 8, 8, 8],
                // Issue 21's round instruments: label flip rate against the true returns,
                // Spearman ρ of the prior mean and of A(τ) with the true returns, drift (the
                // policy's held-out BC loss minus the reference's).
                &[
                    "round", "return", heading, "flip %", "ρ prior", "ρ A", "drift",
                ],
                format!(
                    " evaluations (BC reference {}) ",
                    run.inputs
                        .reference_return
                        .map_or("—".into(), |r| format!("{r:.1}"))
                ),
            ),
            table,
        );
    }
}

/// Evaluation return per round of an alignment run, with the reference's as a line.
fn round_chart(f: &mut Frame, area: Rect, run: &super::data::RunView) {
    let mut rp: Vec<(f64, f64)> = Vec::new();
    if let Some(r0) = run.inputs.reference_return {
        rp.push((0.0, r0));
    }
    rp.extend(
        run.evals
            .iter()
            .enumerate()
            .map(|(i, e)| ((i + 1) as f64, e.mean)),
    );
    let refline: Vec<(f64, f64)> = run
        .inputs
        .reference_return
        .map(|r0| vec![(0.0, r0), (run.evals.len().max(1) as f64, r0)])
        .unwrap_or_default();
    let xb = [0.0, (run.evals.len().max(1)) as f64];
    let yb = bounds(rp.iter().chain(&refline).map(|p| p.1));
    let mut data = vec![Dataset::default()
        .name("return")
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::new().fg(Color::Green))
        .data(&rp)];
    if !refline.is_empty() {
        data.push(
            Dataset::default()
                .name("BC reference")
                .marker(Marker::Dot)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(Color::DarkGray))
                .data(&refline),
        );
    }
    line_chart(
        f,
        area,
        " evaluation return per round ",
        data,
        xb,
        yb,
        "round",
    );
}

/// A curve point's score: success in % (manipulation) or the paper's normalised score.
fn curve_score(p: &CurvePoint) -> f64 {
    p.success.map_or(p.normalised, |s| 100.0 * s)
}

/// A BC run's learning curve: success (or score) against BC steps.
fn curve_chart(f: &mut Frame, area: Rect, curve: &[CurvePoint]) {
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .map(|p| (p.step as f64, curve_score(p)))
        .collect();
    let last = curve.last().map_or(1.0, |p| p.step.max(1) as f64);
    let what = if curve.iter().all(|p| p.success.is_some()) {
        "success %"
    } else {
        "score"
    };
    let data = vec![Dataset::default()
        .name(what)
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::new().fg(Color::Green))
        .data(&pts)];
    let yb = bounds(pts.iter().map(|p| p.1));
    let title = format!(" learning curve: {what} per step ");
    line_chart(f, area, &title, data, [0.0, last], yb, "step");
}

/// The curve's points: step, score, loss, training CPU and wall time.
fn curve_table(f: &mut Frame, area: Rect, curve: &[CurvePoint]) {
    let rows: Vec<Row> = curve
        .iter()
        .rev()
        .map(|p| {
            Row::new(vec![
                p.step.to_string(),
                format!("{:.1}", curve_score(p)),
                p.episodes.to_string(),
                format!("{:.4}", p.loss),
                format!("{:.0}", p.train_cpu_s),
                format!("{:.0}", p.train_wall_s),
            ])
        })
        .collect();
    let heading = if curve.iter().all(|p| p.success.is_some()) {
        "success %"
    } else {
        "score"
    };
    let on = curve.last().map_or("", |p| p.loss_on.as_str());
    f.render_widget(
        titled(
            rows,
            &[8, 10, 9, 16, 8, 8],
            &["step", heading, "episodes", "loss", "CPU s", "wall s"],
            format!(" learning curve (newest first; loss on {on} windows) "),
        ),
        area,
    );
}
