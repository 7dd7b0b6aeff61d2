//! Inline display in Jupyter notebooks (the evcxr kernel).
//!
//! evcxr calls a value's inherent `evcxr_display(&self)` method when a cell evaluates to it;
//! the method prints `EVCXR_BEGIN_CONTENT <mime>`, the content and `EVCXR_END_CONTENT`. The
//! main results implement it: preference sets and diagnostics as HTML tables, report tables
//! as HTML, figures as inline SVG drawn by the same code as `uapa report`, whole reports as
//! HTML with their figures inline. Each also has a `*_html` / [`Rendered`] form for tests.

use crate::data::prefs::PreferenceSet;
use crate::diagnostics::Report as Diagnostics;
use crate::report::figure::{svg, Figure};
use crate::report::table::{Cell, Table};
use crate::report::Report;

/// Content with its MIME type, as evcxr shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// `text/html` or `image/svg+xml`.
    pub mime: &'static str,
    /// The content.
    pub content: String,
}

impl Rendered {
    fn html(content: String) -> Self {
        Rendered {
            mime: "text/html",
            content,
        }
    }

    /// The evcxr display protocol's text for this content.
    pub fn protocol(&self) -> String {
        format!(
            "EVCXR_BEGIN_CONTENT {}\n{}\nEVCXR_END_CONTENT",
            self.mime, self.content
        )
    }

    /// Prints [`Rendered::protocol`] (evcxr reads it from stdout).
    pub fn evcxr_display(&self) {
        println!("{}", self.protocol());
    }
}

/// HTML given as text, shown as HTML.
#[derive(Debug, Clone, PartialEq)]
pub struct Html(pub String);

impl Html {
    /// Shows the HTML in a notebook.
    pub fn evcxr_display(&self) {
        Rendered::html(self.0.clone()).evcxr_display();
    }
}

/// Escapes `&`, `<`, `>` and `"` for HTML text and attributes.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            c => o.push(c),
        }
    }
    o
}

/// A report table of text cells (for ad-hoc tables in notebooks).
pub fn text_table(caption: &str, header: &[&str], rows: Vec<Vec<String>>) -> Table {
    Table {
        name: "table".into(),
        caption: caption.into(),
        header: header.iter().map(|h| h.to_string()).collect(),
        rows: rows
            .into_iter()
            .map(|r| r.into_iter().map(Cell::Text).collect())
            .collect(),
        decimals: 3,
    }
}

fn opt(x: Option<f64>, decimals: usize) -> String {
    x.map_or("–".into(), |v| format!("{v:.decimals$}"))
}

impl Table {
    /// The table as HTML, for a notebook.
    pub fn rendered(&self) -> Rendered {
        Rendered::html(self.html())
    }

    /// Shows the table in a notebook.
    pub fn evcxr_display(&self) {
        self.rendered().evcxr_display();
    }
}

impl Figure {
    /// The figure as SVG (the same drawing as `uapa report`), or an HTML error line.
    pub fn rendered(&self) -> Rendered {
        match svg(self) {
            Ok(s) => Rendered {
                mime: "image/svg+xml",
                content: s,
            },
            Err(e) => Rendered::html(format!(
                "<p>figure {} could not be drawn: {}</p>",
                escape(&self.name),
                escape(&e)
            )),
        }
    }

    /// Shows the figure in a notebook.
    pub fn evcxr_display(&self) {
        self.rendered().evcxr_display();
    }
}

impl Report {
    /// Title, summary, tables and figures (inline SVG) as one HTML block.
    pub fn rendered(&self) -> Rendered {
        let mut s = format!(
            "<h3>{}</h3>\n<p>{}</p>\n",
            escape(&self.title),
            escape(&self.summary)
        );
        for t in &self.tables {
            s.push_str(&t.html());
        }
        for f in &self.figures {
            match f.rendered() {
                r if r.mime == "image/svg+xml" => {
                    s.push_str(&format!("<div>{}</div>\n", r.content))
                }
                r => s.push_str(&r.content),
            }
        }
        Rendered::html(s)
    }

    /// Shows the report in a notebook.
    pub fn evcxr_display(&self) {
        self.rendered().evcxr_display();
    }
}

impl PreferenceSet {
    /// Segments, pairs, votes, and per group its kind, votes, pairs and tie rate.
    pub fn rendered(&self) -> Rendered {
        let rounds = self.rounds();
        let total = self.tally(None).total();
        let mut rows = Vec::new();
        for (g, grp) in self.groups.iter().enumerate() {
            let t = self.tally(Some(g as u16));
            let n = t.total();
            rows.push(vec![
                grp.name.clone(),
                format!("{:?}", grp.kind).to_lowercase(),
                n.to_string(),
                self.votes
                    .iter()
                    .filter(|v| v.group as usize == g)
                    .count()
                    .to_string(),
                opt((n > 0).then(|| t.tie as f64 / n as f64), 3),
            ]);
        }
        let t = text_table(
            &format!(
                "preference set{}: {} segments, {} pairs, {} votes, rounds {:?}",
                self.env
                    .as_deref()
                    .map_or(String::new(), |e| format!(" of {e}")),
                self.segments.len(),
                self.pairs.len(),
                total,
                rounds
            ),
            &[
                "group",
                "kind",
                "votes",
                "(pair, round) tallies",
                "tie rate",
            ],
            rows,
        );
        Rendered::html(escape_table(&t))
    }

    /// Shows the set's summary in a notebook.
    pub fn evcxr_display(&self) {
        self.rendered().evcxr_display();
    }
}

impl Diagnostics {
    /// Whole-set agreement, per round and per group tables.
    pub fn rendered(&self) -> Rendered {
        let s = &self.set;
        let whole = text_table(
            "whole set",
            &[
                "votes",
                "pairs",
                "groups",
                "tie rate",
                "Fleiss κ",
                "Krippendorff α",
                "flip rate",
            ],
            vec![vec![
                s.votes.to_string(),
                s.pairs.to_string(),
                s.groups.to_string(),
                format!("{:.3}", s.tie_rate),
                opt(s.fleiss_kappa, 3),
                opt(s.krippendorff_alpha, 3),
                opt(s.flip_rate, 3),
            ]],
        );
        let rounds = text_table(
            "per round",
            &[
                "round",
                "votes",
                "pairs",
                "tie rate",
                "Fleiss κ",
                "flips from previous",
            ],
            s.rounds
                .iter()
                .map(|r| {
                    vec![
                        r.round.to_string(),
                        r.votes.to_string(),
                        r.pairs.to_string(),
                        format!("{:.3}", r.tie_rate),
                        opt(r.fleiss_kappa, 3),
                        format!("{} of {}", r.flips_from_previous, r.compared_with_previous),
                    ]
                })
                .collect(),
        );
        let groups = text_table(
            "per group (agreement with the other groups' pooled majority)",
            &[
                "group",
                "votes",
                "tie rate",
                "compared pairs",
                "agreement",
                "Dawid–Skene reliability",
            ],
            self.groups
                .iter()
                .map(|g| {
                    vec![
                        g.name.clone(),
                        g.votes.to_string(),
                        format!("{:.3}", g.tie_rate),
                        g.compared.to_string(),
                        opt(g.agreement, 3),
                        opt(
                            self.dawid_skene.reliability.get(g.group as usize).copied(),
                            3,
                        ),
                    ]
                })
                .collect(),
        );
        Rendered::html(
            [whole, rounds, groups]
                .iter()
                .map(escape_table)
                .collect::<Vec<_>>()
                .join("\n"),
        )
    }

    /// Shows the diagnostics in a notebook.
    pub fn evcxr_display(&self) {
        self.rendered().evcxr_display();
    }
}

/// A table of text cells as HTML with its text escaped.
fn escape_table(t: &Table) -> String {
    let mut e = t.clone();
    e.caption = escape(&e.caption);
    e.header = e.header.iter().map(|h| escape(h)).collect();
    for r in &mut e.rows {
        for c in r.iter_mut() {
            if let Cell::Text(s) = c {
                *s = escape(s);
            }
        }
    }
    e.html()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::figure::{Plot, Series};

    #[test]
    fn protocol_wraps_content_with_its_mime_type() {
        let r = Rendered::html("<b>x</b>".into());
        assert_eq!(
            r.protocol(),
            "EVCXR_BEGIN_CONTENT text/html\n<b>x</b>\nEVCXR_END_CONTENT"
        );
    }

    #[test]
    fn figure_renders_as_svg() {
        let f = Figure {
            name: "f".into(),
            title: "a line".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            plot: Plot::Lines {
                series: vec![Series {
                    name: "s".into(),
                    points: vec![(0.0, 0.0), (1.0, 2.0)],
                    band: None,
                }],
                vlines: vec![],
                diagonal: false,
            },
        };
        let r = f.rendered();
        assert_eq!(r.mime, "image/svg+xml");
        assert!(r.content.starts_with("<svg"), "{}", &r.content[..40]);
        assert!(r.content.contains("a line"));
    }

    #[test]
    fn text_is_escaped() {
        let t = text_table("a<b", &["h&"], vec![vec!["<script>".into()]]);
        let h = escape_table(&t);
        assert!(h.contains("a&lt;b") && h.contains("h&amp;") && h.contains("&lt;script&gt;"));
        assert!(!h.contains("<script>"));
    }
}
