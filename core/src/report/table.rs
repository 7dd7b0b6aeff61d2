//! Tables in the paper's format: "mean ± std" cells, the best mean per column in bold,
//! rendered as Markdown, LaTeX (booktabs) and HTML.

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// Text (row labels).
    Text(String),
    /// mean ± std over `n` values.
    Stat {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        std: f64,
        /// Count.
        n: usize,
    },
    /// Nothing.
    Empty,
}

/// A table: a header row and body rows; statistic columns mark their best (highest) mean.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// File stem.
    pub name: String,
    /// Caption.
    pub caption: String,
    /// Column headers.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<Cell>>,
    /// Decimals of statistics.
    pub decimals: usize,
}

impl Table {
    /// The row index of the best mean in column `c`, when the column has at least two
    /// statistics.
    pub fn best(&self, c: usize) -> Option<usize> {
        let stats: Vec<(usize, f64)> = self
            .rows
            .iter()
            .enumerate()
            .filter_map(|(i, r)| match r.get(c) {
                Some(Cell::Stat { mean, .. }) if mean.is_finite() => Some((i, *mean)),
                _ => None,
            })
            .collect();
        if stats.len() < 2 {
            return None;
        }
        stats
            .into_iter()
            .fold(None, |b: Option<(usize, f64)>, x| match b {
                Some(y) if y.1 >= x.1 => Some(y),
                _ => Some(x),
            })
            .map(|x| x.0)
    }

    fn cell(&self, r: usize, c: usize, bold: &dyn Fn(&str) -> String, pm: &str) -> String {
        match &self.rows[r][c] {
            Cell::Text(t) => t.clone(),
            Cell::Empty => "–".into(),
            Cell::Stat { mean, std, .. } => {
                let d = self.decimals;
                let s = format!("{mean:.d$}{pm}{std:.d$}");
                if self.best(c) == Some(r) {
                    bold(&s)
                } else {
                    s
                }
            }
        }
    }

    /// Markdown (pipe table).
    pub fn markdown(&self) -> String {
        let mut s = format!("| {} |\n|", self.header.join(" | "));
        s.push_str(&"---|".repeat(self.header.len()));
        s.push('\n');
        for r in 0..self.rows.len() {
            let cells: Vec<String> = (0..self.rows[r].len())
                .map(|c| self.cell(r, c, &|x| format!("**{x}**"), " ± "))
                .collect();
            s.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
        s
    }

    /// LaTeX with booktabs rules (`\usepackage{booktabs}`).
    pub fn latex(&self) -> String {
        let esc = |x: &str| {
            x.replace('_', "\\_")
                .replace('%', "\\%")
                .replace('&', "\\&")
        };
        let mut s = format!(
            "% {}\n\\begin{{tabular}}{{l{}}}\n\\toprule\n{} \\\\\n\\midrule\n",
            self.caption,
            "c".repeat(self.header.len().saturating_sub(1)),
            self.header
                .iter()
                .map(|h| esc(h))
                .collect::<Vec<_>>()
                .join(" & ")
        );
        for r in 0..self.rows.len() {
            let cells: Vec<String> = (0..self.rows[r].len())
                .map(|c| esc(&self.cell(r, c, &|x| format!("\\textbf{{{x}}}"), " $\\pm$ ")))
                .collect();
            s.push_str(&format!("{} \\\\\n", cells.join(" & ")));
        }
        s.push_str("\\bottomrule\n\\end{tabular}\n");
        s
    }

    /// HTML.
    pub fn html(&self) -> String {
        let mut s = format!("<p><b>{}</b></p>\n<table>\n<tr>", self.caption);
        for h in &self.header {
            s.push_str(&format!("<th>{h}</th>"));
        }
        s.push_str("</tr>\n");
        for r in 0..self.rows.len() {
            s.push_str("<tr>");
            for c in 0..self.rows[r].len() {
                s.push_str(&format!(
                    "<td>{}</td>",
                    self.cell(r, c, &|x| format!("<b>{x}</b>"), " ± ")
                ));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</table>\n");
        s
    }
}
