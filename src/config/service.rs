//! `[record]`, `[log]`: the session recordings and the journal.

use super::*;

/// `[record]`: tlog recording of every session, both directions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Record sessions at all.
    pub enabled: bool,
    /// Directory for `quadposnet-NNNNNN-YYYYmmdd-HHMMSS.tlog` files (created if missing).
    pub dir: PathBuf,
    /// Start a new file after this many bytes.
    pub max_file_bytes: u64,
    /// Keep at most this many files in `dir` (lowest sequence numbers deleted first); 0 = keep all.
    pub keep_files: u32,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            dir: PathBuf::from("tlogs"),
            max_file_bytes: 64 * 1024 * 1024,
            keep_files: 50,
        }
    }
}

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// `[log]`: tracing to stderr.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogConfig {
    /// trace | debug | info | warn | error (RUST_LOG, when set, wins).
    pub level: String,
    /// text | json.
    pub format: LogFormat,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            level: "info".into(),
            format: LogFormat::Text,
        }
    }
}

impl RecordConfig {
    /// Range checks of `[record]`.
    pub fn validate(&self) -> Checked {
        if self.max_file_bytes < 4096 {
            return bad("record.max_file_bytes", "must be at least 4096");
        }
        Ok(())
    }
}

impl LogConfig {
    /// Checks of `[log]`.
    pub fn validate(&self) -> Checked {
        if !["trace", "debug", "info", "warn", "error"].contains(&self.level.as_str()) {
            return bad(
                "log.level",
                format!("`{}` is not one of trace|debug|info|warn|error", self.level),
            );
        }
        Ok(())
    }
}
