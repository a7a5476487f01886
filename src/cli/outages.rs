//! `quadposnet evaluate-outages` flags (clap), converted to the clap-free
//! [`OutageEvalRequest`].

use crate::app::outages::OutageEvalRequest;
use crate::eval::outages::OutageRule;
use clap::Args;
use std::path::PathBuf;

/// `quadposnet evaluate-outages [FILE.tlog]...`: real and simulated GNSS outages, scored
/// against SIM_STATE truth next to the baselines; median / p90 / worst per set.
#[derive(Debug, Clone, Args)]
pub struct OutageCli {
    /// Tlogs to evaluate besides the manifest's (their set is `--files-label`).
    #[arg(value_name = "FILE.tlog")]
    pub files: Vec<PathBuf>,
    /// The set label of the tlogs given by name.
    #[arg(long, default_value = "files", value_name = "LABEL")]
    pub files_label: String,
    /// The SITL corpus manifest (data/sitl-corpus/manifest.json).
    #[arg(long, value_name = "FILE")]
    pub manifest: Option<PathBuf>,
    /// The folder of the manifest's tlogs (out/corpus).
    #[arg(long, value_name = "DIR")]
    pub corpus: Option<PathBuf>,
    /// A manifest split to evaluate (repeat or comma-separate: test,val).
    #[arg(long, value_delimiter = ',', value_name = "SPLIT")]
    pub split: Vec<String>,
    /// ONNX model to run (overrides `[model] path`).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Simulated outage durations, s of autopilot time.
    #[arg(long, value_delimiter = ',', default_values_t = OutageRule::default().durations_s)]
    pub durations: Vec<f64>,
    /// Simulated outage starts, fractions of the usable airborne span.
    #[arg(long, value_delimiter = ',', default_values_t = OutageRule::default().start_fractions)]
    pub starts: Vec<f64>,
    /// Cut from both ends of the airborne span, s of autopilot time.
    #[arg(long, default_value_t = OutageRule::default().margin_s, value_name = "S")]
    pub margin_s: f64,
    /// Print the whole report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

impl OutageCli {
    /// The clap-free request (an error for a nonsensical rule).
    pub fn to_request(&self) -> Result<OutageEvalRequest, String> {
        if self.durations.iter().any(|d| !(d.is_finite() && *d > 0.0)) {
            return Err("--durations must be positive seconds".into());
        }
        if self
            .starts
            .iter()
            .any(|f| !(f.is_finite() && (0.0..=1.0).contains(f)))
        {
            return Err("--starts must be fractions in 0..1".into());
        }
        if !(self.margin_s.is_finite() && self.margin_s >= 0.0) {
            return Err("--margin-s must be >= 0".into());
        }
        Ok(OutageEvalRequest {
            files: self.files.clone(),
            files_label: self.files_label.clone(),
            manifest: self.manifest.clone(),
            corpus: self.corpus.clone(),
            splits: self.split.clone(),
            rule: OutageRule {
                durations_s: self.durations.clone(),
                start_fractions: self.starts.clone(),
                margin_s: self.margin_s,
                ..OutageRule::default()
            },
            json: self.json,
            model: self.model.clone(),
        })
    }
}
