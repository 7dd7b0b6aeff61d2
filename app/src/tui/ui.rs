//! The frame: title, screen tabs, the current screen, the status / prompt line and the
//! help overlay.

use ratatui::layout::{Constraint, Flex, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Clear, Paragraph, Row, Table, Tabs};
use ratatui::Frame;

use super::action::{PromptKind, Screen};
use super::app::App;
use super::keys::Cmd;
use super::screens::Component;

/// Draws the whole UI.
pub fn draw(f: &mut Frame, app: &App) {
    let [title, tabs, body, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Min(3),
        Constraint::Length(1),
    ])
    .areas(f.area());
    let help_keys = app.keys.keys_of(Cmd::Help);
    let left = format!(" uapa · {}", app.ws.title);
    let right = format!("{help_keys}: help ");
    let pad = (title.width as usize).saturating_sub(left.chars().count() + right.chars().count());
    f.render_widget(
        Paragraph::new(format!("{left}{}{right}", " ".repeat(pad)))
            .style(Style::new().bg(Color::Blue).fg(Color::White)),
        title,
    );
    let titles: Vec<String> = Screen::ALL.iter().map(|s| s.title().to_string()).collect();
    f.render_widget(
        Tabs::new(titles)
            .select(app.screen.index())
            .highlight_style(Style::new().fg(Color::Yellow).add_modifier(Modifier::BOLD))
            .divider("│"),
        tabs,
    );
    let ws = &app.ws;
    match app.screen {
        Screen::Trajectories => app.trajectories.draw(f, body, ws),
        Screen::Pairs => app.pairs.draw(f, body, ws),
        Screen::Groups => app.groups.draw(f, body, ws),
        Screen::Training => app.training.draw(f, body, ws),
        Screen::Label => app.label.draw(f, body, ws),
    }
    let line = match &app.prompt {
        Some(p) => {
            let what = match p.kind {
                PromptKind::Search => {
                    "filter (text, or col>x col<x col=x; enter applies, esc cancels)"
                }
                PromptKind::Export => "export rows to (.csv or .parquet)",
                PromptKind::Report => "write a report of the selection to folder",
            };
            Line::from(vec![
                Span::styled(format!("{what}: "), Style::new().fg(Color::Yellow)),
                Span::raw(p.text.clone()),
                Span::styled("█", Style::new().fg(Color::Yellow)),
            ])
        }
        None => {
            let busy = if app.busy {
                "updating posteriors… "
            } else {
                ""
            };
            Line::from(format!(" {busy}{}", app.status))
        }
    };
    f.render_widget(Paragraph::new(line), status);
    if app.help {
        help(f, f.area(), app);
    }
}

fn help(f: &mut Frame, area: Rect, app: &App) {
    let entries: Vec<(String, &str)> = Cmd::TABLE
        .iter()
        .map(|(c, _, _, text)| (app.keys.keys_of(*c), *text))
        .collect();
    let cols = if area.width >= 78 { 2 } else { 1 };
    let per = entries.len().div_ceil(cols);
    let w = area.width.min(if cols == 2 { 80 } else { 48 });
    let h = (per as u16 + 3).min(area.height);
    let [r] = Layout::horizontal([Constraint::Length(w)])
        .flex(Flex::Center)
        .areas(area);
    let [r] = Layout::vertical([Constraint::Length(h)])
        .flex(Flex::Center)
        .areas(r);
    let rows: Vec<Row> = (0..per)
        .map(|i| {
            let mut cells = Vec::new();
            for c in 0..cols {
                if let Some((k, t)) = entries.get(c * per + i) {
                    cells.push(k.clone());
                    cells.push(t.to_string());
                } else {
                    cells.push(String::new());
                    cells.push(String::new());
                }
            }
            Row::new(cells)
        })
        .collect();
    let widths: Vec<Constraint> = (0..cols)
        .flat_map(|_| [Constraint::Length(11), Constraint::Length(27)])
        .collect();
    f.render_widget(Clear, r);
    f.render_widget(
        Table::new(rows, widths).block(
            Block::bordered()
                .title(" keys · any key closes · rebind in keys.toml (see --help) ")
                .style(Style::new().fg(Color::White)),
        ),
        r,
    );
}
