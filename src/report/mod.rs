//! Reports: SVG plots of missions and comparisons, markdown helpers, and the
//! rules that turn a report's numbers into its "What this shows" sentences.

pub mod claims;
pub mod markdown;
pub mod plots;
