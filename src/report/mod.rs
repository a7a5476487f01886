//! Reports for people: SVG plots (plotters) and CSV files (the `csv` crate).

pub mod csv;
pub mod svg;
