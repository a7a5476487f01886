//! quadposnet: GNSS-denied neural dead reckoning for quadrotors, as a MAVLink companion daemon.

pub mod engine;
