//! Translation between MAVLink bytes/messages and engine types; the only place that knows MAVLink structs.

pub mod decode;
pub mod encode;
pub mod frame;
pub mod signing;
