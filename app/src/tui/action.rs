//! Everything that can change the UI's state. Keys become actions; background jobs send
//! actions back; only [`crate::tui::app::App::update`] applies them.

use uapa_core::data::prefs::{PreferenceSet, Vote};
use uapa_core::diagnostics::Report;

/// The screens, in tab order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Screen {
    /// Per-trajectory (or per-segment) Beta posteriors.
    Trajectories,
    /// Pairs, their votes and margins.
    Pairs,
    /// Annotator groups and rounds.
    Groups,
    /// A run directory followed while it is written.
    Training,
    /// Hand labelling of the suggested queries.
    Label,
}

impl Screen {
    /// All screens in tab order.
    pub const ALL: [Screen; 5] = [
        Screen::Trajectories,
        Screen::Pairs,
        Screen::Groups,
        Screen::Training,
        Screen::Label,
    ];

    /// Tab title.
    pub fn title(self) -> &'static str {
        match self {
            Screen::Trajectories => "Trajectories",
            Screen::Pairs => "Pairs",
            Screen::Groups => "Groups",
            Screen::Training => "Training",
            Screen::Label => "Label",
        }
    }

    /// Position in [`Screen::ALL`].
    pub fn index(self) -> usize {
        Screen::ALL.iter().position(|s| *s == self).unwrap_or(0)
    }
}

/// What a text prompt at the bottom line is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PromptKind {
    /// `/`: filter rows.
    Search,
    /// `e`: file to export the selection to.
    Export,
    /// `r`: folder to write a report of the selection to.
    Report,
}

/// One state change.
#[derive(Debug, Clone)]
pub enum Action {
    /// Leave.
    Quit,
    /// Show a screen.
    Show(Screen),
    /// Next / previous screen (`Tab` / `BackTab`).
    Cycle(i32),
    /// Toggle the help overlay.
    Help,
    /// Move the selection by this many rows (negative: up).
    Move(i64),
    /// Jump to the first / last row.
    Jump(bool),
    /// Sort by the next column.
    SortNext,
    /// Reverse the sort order.
    SortReverse,
    /// Open or close the selected row's detail.
    Select,
    /// Close overlays, details and prompts.
    Back,
    /// Change the observation (true) or action (false) dimension shown, by `delta`.
    Dim(bool, i32),
    /// Open a prompt.
    Prompt(PromptKind),
    /// Type into the prompt.
    Input(char),
    /// Delete the prompt's last character.
    Backspace,
    /// Accept the prompt.
    Submit,
    /// Vote on the current query.
    Vote(Vote),
    /// A vote on this pair was recorded; its P(a≻b) before the vote (for the label screen).
    Voted(u32, f64),
    /// Undo the last answer.
    Undo,
    /// Skip the current query.
    Skip,
    /// Diagnostics recomputed in the background (after votes).
    Diagnosed(Box<(PreferenceSet, Report)>),
    /// Time passed: look at the followed run directory again.
    Tick,
    /// A background job finished, with a message for the status line.
    Done(String),
    /// A background job failed.
    Failed(String),
}
