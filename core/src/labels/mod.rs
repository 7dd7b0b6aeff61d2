//! Where votes come from: scripted annotator groups with known noise models, and people
//! labelling by hand.
//!
//! | module | holds |
//! |---|---|
//! | [`annotators`] | scripted groups over rounds (the paper's iterative protocol, §5 and App. D.4) |
//! | [`session`] | a hand-labelling session: vote, skip, undo, the set saved after each |
//!
//! May import: [`crate::data`] and [`crate::io`].

pub mod annotators;
pub mod session;
