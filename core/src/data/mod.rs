//! The data model every stage shares: trajectories, preference sets, and their DataFrame
//! views.
//!
//! | module | holds |
//! |---|---|
//! | [`store`] | the columnar [`TrajectoryStore`](store::TrajectoryStore): episodes as row ranges, `qlearning_rows()` |
//! | [`prefs`] | [`PreferenceSet`](prefs::PreferenceSet): segments, pairs, vote counts per group and round, merging |
//! | [`frames`] | polars DataFrames of episodes, transitions, pairs and votes |
//!
//! May import: nothing of the crate. Reading and writing these types (the preference-set
//! JSON, Parquet/CSV tables, every dataset format) is [`crate::io`]'s; the model stays free
//! of files so that every reader and writer can build on it without a circle.

pub mod frames;
pub mod prefs;
pub mod store;
