//! The machine-learning seam: what the engine asks of a position regressor, nothing more.
//!
//! The engine hands a [`ImuWindow`] (fixed length, resampled to the model's rate, SI units,
//! body FRD) and gets a [`Prediction`] (change of position over the window). It never knows
//! whether tract, a test double or something else answers. Implementations convert the window
//! into their own input layout (channel order, units, normalisation, frame) as their metadata
//! says; the engine does not.

use std::fmt;

/// The shape of window a regressor consumes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowSpec {
    /// Samples per window.
    pub len: usize,
    /// Samples per window step (the stride between consecutive windows during training).
    pub stride: usize,
    /// Sample rate the model was trained at.
    pub rate_hz: f64,
}

/// The frame in which a regressor reports its change of position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputFrame {
    /// North-East-Down, as the training data's navigation frame (the paper's choice).
    Ned,
    /// A level frame rotated by the vehicle's yaw at the window start: x forward, y right,
    /// z down. The engine rotates it into NED with the autopilot's yaw.
    Heading,
}

/// One window of IMU samples, oldest first, in SI units in the body FRD frame.
///
/// `acc_frd_mps2` is specific force (at rest and level, z ≈ −9.81 m/s²).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImuWindow {
    /// Specific force, m/s², body FRD, one row per sample.
    pub acc_frd_mps2: Vec<[f32; 3]>,
    /// Angular rate, rad/s, body FRD, one row per sample.
    pub gyro_frd_rps: Vec<[f32; 3]>,
}

impl ImuWindow {
    /// Number of samples in the window.
    pub fn len(&self) -> usize {
        self.acc_frd_mps2.len()
    }
    /// True when the window holds no samples.
    pub fn is_empty(&self) -> bool {
        self.acc_frd_mps2.is_empty()
    }
}

/// A regressor's answer for one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Change of position over the window, metres, in [`Regressor::output_frame`].
    pub dp_m: [f64; 3],
    /// One-sigma uncertainty per axis in metres, when the model has its own.
    pub sigma_m: Option<[f64; 3]>,
}

/// Why a prediction could not be made.
#[derive(Debug, Clone, PartialEq)]
pub enum RegressorError {
    /// The window does not have the length the model needs.
    WrongLength { expected: usize, got: usize },
    /// The window or the output holds NaN or infinity.
    NonFinite,
    /// The backend failed (message from the backend).
    Backend(String),
}

impl fmt::Display for RegressorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RegressorError::WrongLength { expected, got } => {
                write!(f, "window has {got} samples, model needs {expected}")
            }
            RegressorError::NonFinite => write!(f, "non-finite value in window or output"),
            RegressorError::Backend(m) => write!(f, "inference backend: {m}"),
        }
    }
}

impl std::error::Error for RegressorError {}

/// A position regressor: QuadPosNet (SH or MH), QuadNet, or a test double.
pub trait Regressor: Send {
    /// The window this regressor consumes.
    fn spec(&self) -> WindowSpec;
    /// The frame of [`Prediction::dp_m`].
    fn output_frame(&self) -> OutputFrame;
    /// Predict the change of position over `window`.
    fn predict(&mut self, window: &ImuWindow) -> Result<Prediction, RegressorError>;
    /// What it was trained on, when known (a model's sidecar), to check the stream against.
    fn trained_on(&self) -> Option<crate::model_fit::TrainedOn> {
        None
    }
    /// Per-sample statistics of its training inputs, when known (a model's sidecar), to judge
    /// whether a window is like what it learned from ([`crate::ood`]).
    fn input_stats(&self) -> Option<crate::ood::InputStats> {
        None
    }
}
