//! Plain-text rendering of summaries for the terminal.

use std::fmt::Write;

use uapa_core::data::store::Spread;
use uapa_core::io::inspect::{DatasetSummary, PrefSummary, Summary};

/// Renders a summary as aligned `key: value` lines.
pub fn summary(s: &Summary) -> String {
    match s {
        Summary::Dataset(d) => dataset(d),
        Summary::Preferences(p) => prefs(p),
    }
}

fn spread(s: &Option<Spread>, digits: usize) -> String {
    match s {
        Some(s) => format!(
            "min {:.d$}  mean {:.d$}  max {:.d$}",
            s.min,
            s.mean,
            s.max,
            d = digits
        ),
        None => "—".into(),
    }
}

fn dataset(d: &DatasetSummary) -> String {
    let mut o = String::new();
    let w = &mut o;
    let _ = writeln!(w, "{}  ({})", d.path.display(), d.format);
    if let Some(e) = &d.env {
        let _ = writeln!(w, "  env            {e}");
    }
    let _ = writeln!(w, "  transitions    {}", d.transitions);
    if let Some(n) = &d.nonfinite {
        let _ = writeln!(
            w,
            "  NOT FINITE     {} values in {} rows; first: `{}` {}. Commands that compute refuse this file",
            n.count, n.rows, n.first.key, n.first
        );
    }
    let _ = writeln!(
        w,
        "  episodes       {}  (terminal {}, timeout {}, partial {}{})",
        d.episodes,
        d.ends.terminal,
        d.ends.timeout,
        d.ends.partial,
        if d.trailing_partial {
            "; the last one is cut off"
        } else {
            ""
        }
    );
    let _ = writeln!(w, "  episode length {}", spread(&d.episode_len, 1));
    let _ = writeln!(w, "  return         {}", spread(&d.returns, 2));
    let _ = writeln!(
        w,
        "  dims           obs {}  act {}{}",
        d.obs_dim,
        d.act_dim,
        d.state_dim
            .map(|s| format!("  state {s}"))
            .unwrap_or_default()
    );
    if let Some(q) = d.qlearning_rows {
        let _ = writeln!(
            w,
            "  qlearning rows {q}  (index space of published preference labels)"
        );
    }
    if !d.obs_keys.is_empty() {
        let keys: Vec<String> = d
            .obs_keys
            .iter()
            .map(|(k, n)| format!("{k}[{n}]"))
            .collect();
        let _ = writeln!(w, "  obs keys       {}", keys.join(" "));
    }
    for (k, n) in &d.masks {
        let _ = writeln!(w, "  mask/{k:<9} {n} demos");
    }
    if let Some(h) = &d.sha256 {
        let _ = writeln!(w, "  sha256         {h}");
    }
    o
}

fn prefs(p: &PrefSummary) -> String {
    let mut o = String::new();
    let w = &mut o;
    let _ = writeln!(w, "{}  ({})", p.path.display(), p.format);
    if let Some(e) = &p.env {
        let _ = writeln!(w, "  env            {e}");
    }
    let lens: Vec<String> = p.segment_lengths.iter().map(u32::to_string).collect();
    let _ = writeln!(
        w,
        "  pairs          {}  over {} segments of length {}  ({} index space, max end {})",
        p.pairs,
        p.segments,
        lens.join("/"),
        p.index_space.as_str(),
        p.max_end
    );
    let rounds: Vec<String> = p.rounds.iter().map(u16::to_string).collect();
    let _ = writeln!(w, "  rounds         {}", rounds.join(", "));
    let _ = writeln!(
        w,
        "  {:<22} {:>9} {:>7} {:>7} {:>7} {:>7}",
        "group", "kind", "first", "second", "tie", "total"
    );
    for g in &p.groups {
        let pct = |x: u64| {
            if g.total == 0 {
                0.0
            } else {
                100.0 * x as f64 / g.total as f64
            }
        };
        let _ = writeln!(
            w,
            "  {:<22} {:>9} {:>7} {:>7} {:>7} {:>7}   ties {:.1}%",
            g.name,
            format!("{:?}", g.kind).to_lowercase(),
            g.first,
            g.second,
            g.tie,
            g.total,
            pct(g.tie)
        );
    }
    if let Some(n) = p.metadata.get(uapa_core::io::labels::SELF_PAIRS_KEY) {
        let _ = writeln!(
            w,
            "  note           {n} queries compared a segment with itself and were left out"
        );
    }
    if let Some(u) = p
        .metadata
        .get("pt/unlabelled_indices")
        .filter(|u| *u != "0")
    {
        let _ = writeln!(
            w,
            "  note           {u} extra indices in the files carry no label (normal for PT)"
        );
    }
    o
}
