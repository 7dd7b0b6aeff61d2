//! The cells of an experiment grid: one (method, variant, noise, seed) and its config, and a
//! finished cell's results. Used by [`super::experiment`] and [`super::tables`].

use std::ops::RangeInclusive;

use crate::align::method::Method;
use crate::run::pipeline::{TrainConfig, TrainResult};

/// One cell of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Method.
    pub method: Method,
    /// The variant's name, when the grid has variants.
    pub variant: Option<String>,
    /// Noise setting (the label noise string), or `labels` for given label files.
    pub noise: String,
    /// Seed.
    pub seed: u64,
    /// The Diff-CPL arm the grid pairs this arm with in its UAPA − CPL differences, by the
    /// grid's design (not by which cells have finished): the same variant when the grid
    /// runs Diff-CPL on it, otherwise the grid's first variant that Diff-CPL runs (`None`
    /// inside: a grid without variants). Unset (`None` outside) when the grid has no
    /// Diff-CPL.
    pub cpl_partner: Option<Option<String>>,
    /// The cell's full config.
    pub config: TrainConfig,
}

impl Cell {
    /// Its folder name under `cells/`.
    pub fn name(&self) -> String {
        let noise: String = self
            .noise
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        match &self.variant {
            Some(v) => format!("{}-{v}-{noise}-s{}", self.method.name(), self.seed),
            None => format!("{}-{}-s{}", self.method.name(), noise, self.seed),
        }
    }

    /// The row of the tables it belongs to: the method, or `method/variant`.
    pub fn arm(&self) -> String {
        match &self.variant {
            Some(v) => format!("{}/{v}", self.method.name()),
            None => self.method.name().into(),
        }
    }
}

/// A finished cell's row of the results.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    /// The cell.
    pub cell: Cell,
    /// Its results.
    pub result: TrainResult,
}

/// Parses a cell selection such as `10-29,40-49` or `3` (0-based indices, as `uapa
/// experiment status` numbers them) into inclusive ranges, in the order given. The error
/// says which part is wrong. Whether the cells exist is checked where the grid is known
/// ([`crate::run::experiment::prepare_experiment`]); ranges are never expanded, so a huge
/// one costs nothing before that check refuses it.
pub fn parse_cell_list(spec: &str) -> Result<Vec<RangeInclusive<usize>>, String> {
    let index = |s: &str| {
        s.trim().parse::<usize>().map_err(|_| {
            format!(
                "`{}` is not a cell index (expected e.g. `10-29,40-49`)",
                s.trim()
            )
        })
    };
    let mut out = Vec::new();
    for part in spec.split(',').filter(|p| !p.trim().is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (index(a)?, index(b)?),
            None => {
                let i = index(part)?;
                (i, i)
            }
        };
        if lo > hi {
            return Err(format!("`{}`: the range runs backwards", part.trim()));
        }
        out.push(lo..=hi);
    }
    if out.is_empty() {
        return Err(format!(
            "`{spec}` selects no cell (expected e.g. `10-29,40-49`)"
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::parse_cell_list;

    #[test]
    fn cell_lists_take_indices_and_inclusive_ranges() {
        assert_eq!(parse_cell_list("3").unwrap(), vec![3..=3]);
        assert_eq!(
            parse_cell_list("3-4, 0,1-2,4").unwrap(),
            vec![3..=4, 0..=0, 1..=2, 4..=4]
        );
        assert_eq!(parse_cell_list("10-12,40").unwrap(), vec![10..=12, 40..=40]);
        // Not expanded: the grid's size is checked later, at no cost here.
        assert_eq!(
            parse_cell_list("0-18446744073709551615").unwrap(),
            vec![0..=usize::MAX]
        );
    }

    #[test]
    fn bad_cell_lists_say_what_is_wrong() {
        assert!(parse_cell_list("4-2").unwrap_err().contains("backwards"));
        assert!(parse_cell_list("a-2").unwrap_err().contains("`a`"));
        assert!(parse_cell_list(" , ").unwrap_err().contains("no cell"));
        assert!(parse_cell_list("-1").is_err());
    }
}
