//! Neural inference for the daemon: model metadata, the tract-backed [`TractRegressor`] behind
//! the engine's [`Regressor`](crate::engine::regressor::Regressor) seam, seed ensembles of
//! them, and `model check`.

pub mod check;
pub mod ensemble;
pub mod guard;
pub mod meta;
pub mod tract;

pub use check::{model_check, CheckReport};
pub use meta::{ModelMeta, OutputKind, TensorSpec};
pub use tract::TractRegressor;

/// NED change of position from a model's raw output and the heading at the window start
/// (what a window's output means, for evaluation and training; the engine's regressor seam
/// does the same through [`TractRegressor::to_prediction`]).
pub fn raw_to_ned(kind: OutputKind, raw: &[f32], yaw0_rad: f64) -> [f64; 3] {
    let p = TractRegressor::to_prediction(kind, raw).dp_m;
    match kind {
        OutputKind::DpNed => p,
        OutputKind::DpHeading | OutputKind::DistDown => {
            crate::dataset::window::heading_to_ned(p, yaw0_rad)
        }
    }
}

use std::path::PathBuf;

/// Why a model could not be loaded or does not match its contract.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The metadata sidecar is missing, unparsable or inconsistent.
    #[error("{path}: metadata: {msg}")]
    Meta { path: PathBuf, msg: String },
    /// The ONNX file's inputs or outputs do not match the metadata (the contract).
    #[error("{path}: model does not match its metadata: {msg}")]
    Mismatch { path: PathBuf, msg: String },
    /// The graph declares a tensor too large to load (an "ONNX bomb"); refused before tract.
    #[error("{path}: refused before loading: {msg}")]
    TooLarge { path: PathBuf, msg: String },
    /// tract could not load, optimise or run the model.
    #[error("{path}: tract: {msg}")]
    Tract { path: PathBuf, msg: String },
    /// The file's sha256 is not the one recorded.
    #[error("{path}: sha256 {actual} does not match recorded {recorded}")]
    Checksum {
        path: PathBuf,
        actual: String,
        recorded: String,
    },
}

/// Hex sha256 of a byte slice.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}
