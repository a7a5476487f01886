//! Reports for people: small dependency-free SVG plots and CSV writing helpers.

pub mod svg;
