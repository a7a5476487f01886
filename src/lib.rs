//! quadposnet: GNSS-denied neural dead reckoning for quadrotors, as a MAVLink companion daemon.

pub mod app;
pub mod engine;
pub mod io;
pub mod mav;
