//! quadposnet: GNSS-denied neural dead reckoning for quadrotors, as a MAVLink companion daemon.

pub mod dataset;
pub mod engine;
pub mod eval;
pub mod nn;
#[cfg(feature = "train")]
pub mod train;
