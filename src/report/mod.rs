//! Reports: a report as a value rendered to markdown and HTML
//! ([`document`], [`html`]), SVG plots of missions and comparisons, the
//! mission replay of a run's page ([`replay`]), markdown helpers, and the
//! rules that turn a report's numbers into its "What this shows" sentences.

pub mod chart;
pub mod claims;
pub mod document;
pub mod html;
pub mod markdown;
pub mod plots;
pub mod replay;
pub mod sections;
