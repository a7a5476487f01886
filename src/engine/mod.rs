//! The pure, synchronous core: no tokio, sockets, files or clocks; every input carries its time.

pub mod regressor;
