//! The cells of an experiment grid: one (method, variant, noise, seed) and its config, and a
//! finished cell's results. Used by [`super::experiment`] and [`super::tables`].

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
