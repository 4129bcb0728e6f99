//! Reports: SVG plots of missions and comparisons, and markdown tables.

pub mod plots;
