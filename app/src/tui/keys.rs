//! Key bindings: named commands, default keys, and a TOML file that overrides them.
//!
//! The file maps command names to one key or a list of keys:
//!
//! ```toml
//! quit = ["q", "ctrl-c"]
//! sort = "o"
//! vote-first = "left"
//! ```
//!
//! Keys are a character (`q`, `=`, `?`), a name (`tab`, `backtab`, `enter`, `esc`, `space`,
//! `up`, `down`, `left`, `right`, `pgup`, `pgdn`, `home`, `end`, `backspace`, `f1`…`f12`) or
//! either with `ctrl-` / `alt-` in front.

use std::collections::BTreeMap;
use std::path::Path;

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// A command a key can be bound to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Cmd {
    /// Quit.
    Quit,
    /// Help overlay.
    Help,
    /// Next screen.
    NextScreen,
    /// Previous screen.
    PrevScreen,
    /// Trajectories screen.
    ShowTrajectories,
    /// Pairs screen.
    ShowPairs,
    /// Groups screen.
    ShowGroups,
    /// Training screen.
    ShowTraining,
    /// Label screen.
    ShowLabel,
    /// Row up.
    Up,
    /// Row down.
    Down,
    /// Page up.
    PageUp,
    /// Page down.
    PageDown,
    /// First row.
    Top,
    /// Last row.
    Bottom,
    /// Sort by the next column.
    Sort,
    /// Reverse the sort.
    Reverse,
    /// Filter rows.
    Search,
    /// Open / close the selected row.
    Select,
    /// Close.
    Back,
    /// Export the selection.
    Export,
    /// Report on the selection.
    Report,
    /// Next observation dimension.
    ObsNext,
    /// Previous observation dimension.
    ObsPrev,
    /// Next action dimension.
    ActNext,
    /// Previous action dimension.
    ActPrev,
    /// Vote for the first (left) segment.
    VoteFirst,
    /// Vote for the second (right) segment.
    VoteSecond,
    /// Vote "equally good".
    VoteTie,
    /// Undo the last answer.
    Undo,
    /// Skip the query.
    Skip,
}

impl Cmd {
    /// Every command with its name in the TOML file, default keys and help text.
    pub const TABLE: &'static [(Cmd, &'static str, &'static [&'static str], &'static str)] = &[
        (Cmd::Quit, "quit", &["q", "ctrl-c"], "quit"),
        (Cmd::Help, "help", &["?", "f1"], "this help"),
        (Cmd::NextScreen, "next-screen", &["tab"], "next screen"),
        (
            Cmd::PrevScreen,
            "prev-screen",
            &["backtab"],
            "previous screen",
        ),
        (
            Cmd::ShowTrajectories,
            "show-trajectories",
            &["f2"],
            "trajectories screen",
        ),
        (Cmd::ShowPairs, "show-pairs", &["f3"], "pairs screen"),
        (Cmd::ShowGroups, "show-groups", &["f4"], "groups screen"),
        (
            Cmd::ShowTraining,
            "show-training",
            &["f5"],
            "training screen",
        ),
        (Cmd::ShowLabel, "show-label", &["f6"], "label screen"),
        (Cmd::Up, "up", &["up", "k"], "row up"),
        (Cmd::Down, "down", &["down", "j"], "row down"),
        (Cmd::PageUp, "page-up", &["pgup"], "page up"),
        (Cmd::PageDown, "page-down", &["pgdn", "space"], "page down"),
        (Cmd::Top, "top", &["home", "g"], "first row"),
        (Cmd::Bottom, "bottom", &["end", "G"], "last row"),
        (Cmd::Sort, "sort", &["s"], "sort by the next column"),
        (Cmd::Reverse, "reverse", &["S"], "reverse the sort order"),
        (Cmd::Search, "search", &["/"], "filter (text, col>x, col<x)"),
        (Cmd::Select, "select", &["enter"], "open/close selected row"),
        (Cmd::Back, "back", &["esc"], "close help/detail/prompt"),
        (Cmd::Export, "export", &["e"], "export rows (.csv/.parquet)"),
        (Cmd::Report, "report", &["r"], "report on the selection"),
        (Cmd::ObsNext, "obs-next", &["]"], "next observation dim."),
        (Cmd::ObsPrev, "obs-prev", &["["], "prev. observation dim."),
        (Cmd::ActNext, "act-next", &["}"], "next action dim."),
        (Cmd::ActPrev, "act-prev", &["{"], "prev. action dim."),
        (
            Cmd::VoteFirst,
            "vote-first",
            &["1"],
            "label: left is better",
        ),
        (
            Cmd::VoteSecond,
            "vote-second",
            &["2"],
            "label: right is better",
        ),
        (Cmd::VoteTie, "vote-tie", &["="], "label: equally good"),
        (Cmd::Undo, "undo", &["u"], "label: undo last answer"),
        (Cmd::Skip, "skip", &["n"], "label: skip this query"),
    ];

    /// The command called `name` in the TOML file.
    pub fn from_name(name: &str) -> Option<Cmd> {
        Cmd::TABLE
            .iter()
            .find(|(_, n, _, _)| *n == name)
            .map(|(c, ..)| *c)
    }
}

/// A key as the bindings see it: code plus ctrl/alt.
pub type Key = (KeyCode, bool, bool);

/// Parses a key description (see the module docs).
pub fn parse_key(s: &str) -> Result<Key, String> {
    let mut rest = s;
    let (mut ctrl, mut alt) = (false, false);
    loop {
        if let Some(r) = rest.strip_prefix("ctrl-") {
            ctrl = true;
            rest = r;
        } else if let Some(r) = rest.strip_prefix("alt-") {
            alt = true;
            rest = r;
        } else {
            break;
        }
    }
    let code = match rest {
        "tab" => KeyCode::Tab,
        "backtab" | "shift-tab" => KeyCode::BackTab,
        "enter" => KeyCode::Enter,
        "esc" => KeyCode::Esc,
        "space" => KeyCode::Char(' '),
        "up" => KeyCode::Up,
        "down" => KeyCode::Down,
        "left" => KeyCode::Left,
        "right" => KeyCode::Right,
        "pgup" => KeyCode::PageUp,
        "pgdn" => KeyCode::PageDown,
        "home" => KeyCode::Home,
        "end" => KeyCode::End,
        "backspace" => KeyCode::Backspace,
        f if f.len() > 1 && f.starts_with('f') && f[1..].parse::<u8>().is_ok() => {
            KeyCode::F(f[1..].parse().expect("checked"))
        }
        c if c.chars().count() == 1 => KeyCode::Char(c.chars().next().expect("one char")),
        _ => return Err(format!("unknown key `{s}`")),
    };
    Ok((code, ctrl, alt))
}

/// Shows a key the way [`parse_key`] reads it.
pub fn key_name(k: &Key) -> String {
    let base = match k.0 {
        KeyCode::Tab => "tab".into(),
        KeyCode::BackTab => "backtab".into(),
        KeyCode::Enter => "enter".into(),
        KeyCode::Esc => "esc".into(),
        KeyCode::Char(' ') => "space".into(),
        KeyCode::Up => "up".into(),
        KeyCode::Down => "down".into(),
        KeyCode::Left => "left".into(),
        KeyCode::Right => "right".into(),
        KeyCode::PageUp => "pgup".into(),
        KeyCode::PageDown => "pgdn".into(),
        KeyCode::Home => "home".into(),
        KeyCode::End => "end".into(),
        KeyCode::Backspace => "backspace".into(),
        KeyCode::F(n) => format!("f{n}"),
        KeyCode::Char(c) => c.to_string(),
        _ => "?".into(),
    };
    format!(
        "{}{}{base}",
        if k.1 { "ctrl-" } else { "" },
        if k.2 { "alt-" } else { "" }
    )
}

/// The key bindings in force.
#[derive(Debug, Clone)]
pub struct KeyMap {
    bindings: BTreeMap<Cmd, Vec<Key>>,
}

impl Default for KeyMap {
    fn default() -> Self {
        KeyMap {
            bindings: Cmd::TABLE
                .iter()
                .map(|(c, _, keys, _)| {
                    (
                        *c,
                        keys.iter()
                            .map(|k| parse_key(k).expect("valid default"))
                            .collect(),
                    )
                })
                .collect(),
        }
    }
}

impl KeyMap {
    /// The defaults overridden by a TOML text (see the module docs). Errors name the bad
    /// command or key and list the valid command names.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let t: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        let mut km = KeyMap::default();
        for (name, v) in t {
            let cmd = Cmd::from_name(&name).ok_or_else(|| {
                let names: Vec<&str> = Cmd::TABLE.iter().map(|x| x.1).collect();
                format!(
                    "unknown command `{name}`; commands are: {}",
                    names.join(", ")
                )
            })?;
            let keys: Vec<String> = match v {
                toml::Value::String(s) => vec![s],
                toml::Value::Array(a) => a
                    .into_iter()
                    .map(|x| match x {
                        toml::Value::String(s) => Ok(s),
                        o => Err(format!("`{name}`: expected key strings, found {o}")),
                    })
                    .collect::<Result<_, _>>()?,
                o => {
                    return Err(format!(
                        "`{name}`: expected a key or a list of keys, found {o}"
                    ))
                }
            };
            let keys = keys
                .iter()
                .map(|k| parse_key(k).map_err(|e| format!("`{name}`: {e}")))
                .collect::<Result<Vec<_>, _>>()?;
            km.bindings.insert(cmd, keys);
        }
        Ok(km)
    }

    /// Reads a key file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read key bindings {}: {e}", path.display()))?;
        KeyMap::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The command bound to a key press, if any.
    pub fn command(&self, ev: &KeyEvent) -> Option<Cmd> {
        let ctrl = ev.modifiers.contains(KeyModifiers::CONTROL);
        let alt = ev.modifiers.contains(KeyModifiers::ALT);
        self.bindings
            .iter()
            .find(|(_, keys)| {
                keys.iter()
                    .any(|k| k.0 == ev.code && k.1 == ctrl && k.2 == alt)
            })
            .map(|(c, _)| *c)
    }

    /// The keys of a command, as text (`q, ctrl-c`).
    pub fn keys_of(&self, cmd: Cmd) -> String {
        self.bindings
            .get(&cmd)
            .map(|ks| ks.iter().map(key_name).collect::<Vec<_>>().join(", "))
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_overrides() {
        let km = KeyMap::default();
        let ev = |c| KeyEvent::new(c, KeyModifiers::NONE);
        assert_eq!(km.command(&ev(KeyCode::Char('q'))), Some(Cmd::Quit));
        assert_eq!(
            km.command(&KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)),
            Some(Cmd::Quit)
        );
        assert_eq!(km.command(&ev(KeyCode::Char('c'))), None);
        let km = KeyMap::from_toml("sort = \"o\"\nquit = [\"x\", \"ctrl-q\"]").unwrap();
        assert_eq!(km.command(&ev(KeyCode::Char('o'))), Some(Cmd::Sort));
        assert_eq!(km.command(&ev(KeyCode::Char('s'))), None);
        assert_eq!(km.keys_of(Cmd::Quit), "x, ctrl-q");
        let e = KeyMap::from_toml("sortt = \"o\"").unwrap_err();
        assert!(
            e.contains("unknown command `sortt`") && e.contains("vote-first"),
            "{e}"
        );
        let e = KeyMap::from_toml("sort = \"meta-o\"").unwrap_err();
        assert!(e.contains("unknown key `meta-o`"), "{e}");
        for (_, _, keys, _) in Cmd::TABLE {
            for k in *keys {
                assert_eq!(key_name(&parse_key(k).unwrap()), *k);
            }
        }
    }
}
