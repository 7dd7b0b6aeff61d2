//! The error every reader returns: it names the file, the key, what was expected and what
//! was found, and says what to do about it.

use std::fmt;
use std::path::{Path, PathBuf};

use super::pickle::PickleError;

/// What went wrong while reading a data file.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened at all (missing, unreadable, not the expected container).
    #[error("{}: cannot open: {reason}. {hint}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// What the OS or the HDF5 library said.
        reason: String,
        /// What to do.
        hint: String,
    },
    /// The file exists but holds zero bytes.
    #[error("{}: the file is empty (0 bytes); it was probably cut off while downloading or writing — fetch or regenerate it", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A required dataset, attribute or group is absent.
    #[error("{}: missing `{key}`{}. {hint}", path.display(), fmt_found(found))]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The missing key, as a path inside the file.
        key: String,
        /// What is there instead, when that helps (e.g. the keys present).
        found: Option<String>,
        /// What to do.
        hint: String,
    },
    /// A dataset has an element type this reader does not accept.
    #[error("{}: `{key}` has dtype {found}, expected {expected}", path.display())]
    Dtype {
        /// The file.
        path: PathBuf,
        /// The dataset.
        key: String,
        /// Accepted element types.
        expected: String,
        /// The element type in the file.
        found: String,
    },
    /// A dataset has the wrong rank or length.
    #[error("{}: `{key}` has shape {found}, expected {expected}", path.display())]
    Shape {
        /// The file.
        path: PathBuf,
        /// The dataset.
        key: String,
        /// Expected shape, with symbolic dimensions (e.g. `(N, obs_dim)` with N = 1000).
        expected: String,
        /// Shape found.
        found: String,
    },
    /// A value is outside the range it must lie in (labels, indices, counts).
    #[error("{}: `{key}`: {detail}. {hint}", path.display())]
    Value {
        /// The file.
        path: PathBuf,
        /// The dataset, attribute or entry.
        key: String,
        /// What was wrong, with the offending value.
        detail: String,
        /// What to do.
        hint: String,
    },
    /// A label file refers to data outside the dataset it is paired with.
    #[error("{}: `{key}`[{position}] = {index} with segment length {len} reaches row {end}, but the dataset's {space} index space has {limit} rows. Pair the labels with the dataset they were made for (same env and version), or check the index space", path.display())]
    IndexOutOfRange {
        /// The label file.
        path: PathBuf,
        /// The index array.
        key: String,
        /// Position in the index array.
        position: usize,
        /// The offending start index.
        index: u64,
        /// Segment length.
        len: u32,
        /// One past the last row the segment needs.
        end: u64,
        /// Rows available in that index space.
        limit: u64,
        /// Which index space (e.g. `d4rl-qlearning`).
        space: String,
    },
    /// A pickle was refused by the restricted reader.
    // The cause is part of the message and deliberately not the error's `source`, so a
    // printed chain (`{:#}`) says it once.
    #[error("{}: {reason}. The file is not a plain numpy-array or list pickle; uapa never runs code from pickles", path.display())]
    Pickle {
        /// The file.
        path: PathBuf,
        /// The reader's reason.
        reason: PickleError,
    },
    /// The format could not be recognised.
    #[error("{}: {detail}", path.display())]
    Unrecognised {
        /// The path.
        path: PathBuf,
        /// What was seen and what is supported.
        detail: String,
    },
    /// An I/O error while reading or writing.
    #[error("{}: {reason}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (in the message, not the `source`, so it is said once).
        reason: std::io::Error,
    },
    /// An HDF5 library error at a specific key.
    #[error("{}: HDF5 error at `{key}`: {reason}", path.display())]
    Hdf5 {
        /// The file.
        path: PathBuf,
        /// Where in the file.
        key: String,
        /// What the library said.
        reason: String,
    },
    /// A dataset holds NaN or infinite values ([`crate::io::validate`]).
    #[error("{}: `{key}`: {detail}. The data are not finite there: repair or drop those rows before computing on them (`uapa inspect` reports them)", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The column group (`observations`, `actions`, `rewards`, …).
        key: String,
        /// The first offending value, its row, column, key and episode, and the totals.
        detail: String,
    },
    /// The preference sets read could not be combined (merging, groups).
    #[error(transparent)]
    Pref(#[from] crate::data::prefs::PrefError),
}

fn fmt_found(found: &Option<String>) -> String {
    match found {
        Some(f) => format!(" (found: {f})"),
        None => String::new(),
    }
}

impl ReadError {
    /// Shorthand for an [`ReadError::Io`] error.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        ReadError::Io {
            path: path.to_path_buf(),
            reason: source,
        }
    }

    /// Shorthand for a [`ReadError::Hdf5`] error.
    pub fn hdf5(path: &Path, key: &str, e: impl fmt::Display) -> Self {
        ReadError::Hdf5 {
            path: path.to_path_buf(),
            key: key.to_string(),
            reason: e.to_string(),
        }
    }
}

/// Result alias for readers.
pub type ReadResult<T> = Result<T, ReadError>;
