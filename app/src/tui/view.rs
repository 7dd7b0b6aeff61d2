//! A virtualised table view: which rows pass the filter, in which order, which one is
//! selected and which slice is on screen. Only the visible slice is ever turned into
//! widgets, so the cost of a frame does not grow with the number of rows.

use std::cell::Cell;

use super::data::Columns;

/// Filter, order, selection and scroll position over a [`Columns`] table.
#[derive(Debug, Clone, Default)]
pub struct TableView {
    /// Row indices that pass the filter, in display order.
    pub order: Vec<u32>,
    /// Position of the selected row in `order`.
    pub selected: usize,
    /// First position on screen.
    pub offset: usize,
    /// Sort column and descending flag; `None` keeps the table's own order.
    pub sort: Option<(usize, bool)>,
    /// The filter text as typed.
    pub filter: String,
    /// Rows that fit on screen at the last render (kept by the renderer).
    pub page: Cell<usize>,
}

/// One parsed filter term.
#[derive(Debug, Clone, PartialEq)]
enum Term {
    Cmp(usize, char, f64),
    Text(String),
}

/// Parses `col>x col<=x col=x word…`; a word that is not a comparison matches the row's
/// text (case-insensitive). Errors name the unknown column and list the valid ones.
fn parse_filter(f: &str, names: &[&str]) -> Result<Vec<Term>, String> {
    let mut out = Vec::new();
    for w in f.split_whitespace() {
        let op = w.find(['<', '>', '=']);
        match op {
            Some(i) if i > 0 => {
                let col = &w[..i];
                let rest = &w[i..];
                let (op, num) = if let Some(n) = rest.strip_prefix(">=") {
                    ('g', n)
                } else if let Some(n) = rest.strip_prefix("<=") {
                    ('l', n)
                } else {
                    (rest.chars().next().expect("found"), &rest[1..])
                };
                let c = names
                    .iter()
                    .position(|n| *n == col)
                    .ok_or_else(|| format!("no column `{col}`; columns: {}", names.join(", ")))?;
                let x: f64 = num
                    .parse()
                    .map_err(|_| format!("`{w}`: `{num}` is not a number"))?;
                out.push(Term::Cmp(c, op, x));
            }
            _ => out.push(Term::Text(w.to_lowercase())),
        }
    }
    Ok(out)
}

impl TableView {
    /// A view of every row in table order.
    pub fn new(t: &dyn Columns) -> Self {
        let mut v = TableView::default();
        let _ = v.refresh(t);
        v
    }

    /// Recomputes `order` after the table, the filter or the sort changed; keeps the
    /// selected row selected when it still passes.
    pub fn refresh(&mut self, t: &dyn Columns) -> Result<(), String> {
        let keep = self.order.get(self.selected).copied();
        let terms = match parse_filter(&self.filter, t.names()) {
            Ok(x) => x,
            Err(e) => {
                self.order = (0..t.len() as u32).collect();
                self.sort_rows(t);
                self.selected = 0;
                return Err(e);
            }
        };
        let pass = |i: usize| {
            terms.iter().all(|term| match term {
                Term::Cmp(c, op, x) => {
                    let v = t.number(i, *c);
                    match op {
                        '>' => v > *x,
                        '<' => v < *x,
                        'g' => v >= *x,
                        'l' => v <= *x,
                        _ => v == *x,
                    }
                }
                Term::Text(w) => t.text(i).to_lowercase().contains(w.as_str()),
            })
        };
        self.order = if terms.is_empty() {
            (0..t.len() as u32).collect()
        } else {
            (0..t.len())
                .filter(|&i| pass(i))
                .map(|i| i as u32)
                .collect()
        };
        self.sort_rows(t);
        self.selected = keep
            .and_then(|k| self.order.iter().position(|&r| r == k))
            .unwrap_or(0);
        self.scroll_into_view();
        Ok(())
    }

    fn sort_rows(&mut self, t: &dyn Columns) {
        let Some((c, desc)) = self.sort else {
            return;
        };
        if t.is_text(c) {
            self.order.sort_by(|&x, &y| {
                let o = t.text(x as usize).cmp(t.text(y as usize));
                if desc {
                    o.reverse()
                } else {
                    o
                }
            });
        } else {
            // Keys first (one pass over the column), then a stable sort on them; missing
            // values (NaN) go last either way.
            let mut keyed: Vec<(f64, u32)> = self
                .order
                .iter()
                .map(|&r| (t.number(r as usize, c), r))
                .collect();
            keyed.sort_by(|a, b| match (a.0.is_nan(), b.0.is_nan()) {
                (true, true) => std::cmp::Ordering::Equal,
                (true, false) => std::cmp::Ordering::Greater,
                (false, true) => std::cmp::Ordering::Less,
                _ if desc => b.0.total_cmp(&a.0),
                _ => a.0.total_cmp(&b.0),
            });
            self.order = keyed.into_iter().map(|k| k.1).collect();
        }
    }

    /// The selected row index of the table, if any row passes.
    pub fn current(&self) -> Option<usize> {
        self.order.get(self.selected).map(|&r| r as usize)
    }

    /// Moves the selection by `d` rows, clamped.
    pub fn step(&mut self, d: i64) {
        if self.order.is_empty() {
            self.selected = 0;
            return;
        }
        let last = self.order.len() as i64 - 1;
        self.selected = (self.selected as i64 + d).clamp(0, last) as usize;
        self.scroll_into_view();
    }

    /// To the first or last row.
    pub fn jump(&mut self, end: bool) {
        self.selected = if end {
            self.order.len().saturating_sub(1)
        } else {
            0
        };
        self.scroll_into_view();
    }

    /// Rows per page (at least 1).
    pub fn page_rows(&self) -> usize {
        self.page.get().max(1)
    }

    fn scroll_into_view(&mut self) {
        let page = self.page_rows();
        if self.selected < self.offset {
            self.offset = self.selected;
        } else if self.selected >= self.offset + page {
            self.offset = self.selected + 1 - page;
        }
        self.offset = self.offset.min(self.order.len().saturating_sub(1));
    }

    /// Sorts by the next column (the first sort is by column 1, descending for numbers).
    pub fn sort_next(&mut self, t: &dyn Columns) {
        let n = t.names().len();
        self.sort = Some(match self.sort {
            None => (1.min(n - 1), !t.is_text(1)),
            Some((c, _)) => {
                let c = (c + 1) % n;
                (c, !t.is_text(c))
            }
        });
        let _ = self.refresh(t);
    }

    /// Flips the sort direction.
    pub fn reverse(&mut self, t: &dyn Columns) {
        self.sort = Some(match self.sort {
            None => (0, true),
            Some((c, d)) => (c, !d),
        });
        let _ = self.refresh(t);
    }

    /// The window of `order` to draw for a body of `height` rows (also remembered as the
    /// page size for paging).
    pub fn window(&self, height: usize) -> (usize, &[u32]) {
        self.page.set(height);
        let mut off = self.offset;
        if self.selected >= off + height {
            off = self.selected + 1 - height.max(1);
        }
        let end = (off + height).min(self.order.len());
        (off, &self.order[off.min(end)..end])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct T(Vec<(f64, &'static str)>);
    impl Columns for T {
        fn len(&self) -> usize {
            self.0.len()
        }
        fn names(&self) -> &'static [&'static str] {
            &["id", "x", "name"]
        }
        fn number(&self, r: usize, c: usize) -> f64 {
            if c == 0 {
                r as f64
            } else {
                self.0[r].0
            }
        }
        fn is_text(&self, c: usize) -> bool {
            c == 2
        }
        fn text(&self, r: usize) -> &str {
            self.0[r].1
        }
    }

    #[test]
    fn filter_sort_and_selection() {
        let t = T(vec![
            (0.5, "crowd"),
            (f64::NAN, "scripted"),
            (0.9, "crowd+scripted"),
            (0.1, "crowd"),
        ]);
        let mut v = TableView::new(&t);
        assert_eq!(v.order, [0, 1, 2, 3]);
        v.sort_next(&t);
        assert_eq!(v.sort, Some((1, true)));
        assert_eq!(v.order, [2, 0, 3, 1], "descending, NaN last");
        v.reverse(&t);
        assert_eq!(v.order, [3, 0, 2, 1], "ascending, NaN still last");
        // The selection stayed on row 0 through both sorts (now at position 1).
        assert_eq!((v.selected, v.current()), (1, Some(0)));
        v.step(1);
        assert_eq!(v.current(), Some(2));
        v.filter = "x>0.2 CROWD".into();
        v.refresh(&t).unwrap();
        assert_eq!(v.order, [0, 2]);
        assert_eq!(v.current(), Some(2), "selection follows its row");
        v.filter = "y>1".into();
        let e = v.refresh(&t).unwrap_err();
        assert!(
            e.contains("no column `y`") && e.contains("id, x, name"),
            "{e}"
        );
        v.filter = "x>=0.5 x<=0.5".into();
        v.refresh(&t).unwrap();
        assert_eq!(v.order, [0]);
        v.filter.clear();
        v.sort = Some((2, false));
        v.refresh(&t).unwrap();
        assert_eq!(v.order, [0, 3, 2, 1]);
        v.step(-10);
        assert_eq!(v.selected, 0);
        v.jump(true);
        assert_eq!(v.selected, 3);
    }

    #[test]
    fn window_follows_the_selection() {
        let t = T((0..100).map(|i| (i as f64, "x")).collect());
        let mut v = TableView::new(&t);
        let (off, rows) = v.window(10);
        assert_eq!((off, rows.len()), (0, 10));
        v.step(25);
        let (off, rows) = v.window(10);
        assert_eq!((off, rows[9]), (16, 25));
        v.jump(true);
        let (off, rows) = v.window(10);
        assert_eq!((off, rows.len(), rows[9]), (90, 10, 99));
    }
}
