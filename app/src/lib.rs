//! Library side of the `uapa` binary: the terminal UI, kept in a library so its tests and
//! frame-render benchmark can drive it without a terminal.

pub mod tui;
