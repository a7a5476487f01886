//! Learning-rate schedules of the training loop: constant (the paper's Adam at 1e-3, the
//! default, which every committed model before issue 17 was trained with) or cosine decay.

/// How the learning rate changes over the optimiser steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LrSchedule {
    /// `lr` at every step.
    #[default]
    Constant,
    /// Cosine decay from `lr` at the first step to `lr · COSINE_FLOOR` at the last step of
    /// `max_epochs` (per step, not per epoch). Early stopping still applies.
    Cosine,
}

/// The cosine schedule ends at this fraction of the initial learning rate.
pub const COSINE_FLOOR: f64 = 0.01;

impl LrSchedule {
    /// Parses `constant` or `cosine`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "constant" | "none" => Some(LrSchedule::Constant),
            "cosine" | "cos" => Some(LrSchedule::Cosine),
            _ => None,
        }
    }

    /// Name as the CLI takes it.
    pub fn as_str(self) -> &'static str {
        match self {
            LrSchedule::Constant => "constant",
            LrSchedule::Cosine => "cosine",
        }
    }

    /// Learning rate at step `step` (0-based) of `total` steps, starting from `lr`.
    pub fn lr_at(self, lr: f64, step: usize, total: usize) -> f64 {
        match self {
            LrSchedule::Constant => lr,
            LrSchedule::Cosine => {
                let span = total.saturating_sub(1).max(1) as f64;
                let f = (step.min(total.saturating_sub(1)) as f64 / span).clamp(0.0, 1.0);
                let lo = lr * COSINE_FLOOR;
                lo + 0.5 * (lr - lo) * (1.0 + (std::f64::consts::PI * f).cos())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_is_flat_and_cosine_runs_from_lr_to_the_floor() {
        assert_eq!(LrSchedule::Constant.lr_at(1e-3, 500, 1000), 1e-3);
        let c = LrSchedule::Cosine;
        assert!((c.lr_at(1e-3, 0, 1000) - 1e-3).abs() < 1e-15);
        assert!((c.lr_at(1e-3, 999, 1000) - 1e-5).abs() < 1e-15);
        // halfway: the mean of the two ends
        let mid = c.lr_at(1e-3, 500, 1001);
        assert!((mid - 0.5 * (1e-3 + 1e-5)).abs() < 1e-12, "{mid}");
        // monotone, and past the end it stays at the floor
        let v: Vec<f64> = (0..1000).map(|s| c.lr_at(1e-3, s, 1000)).collect();
        assert!(v.windows(2).all(|w| w[1] <= w[0]));
        assert!((c.lr_at(1e-3, 5000, 1000) - 1e-5).abs() < 1e-15);
        assert_eq!(LrSchedule::parse("Cosine"), Some(LrSchedule::Cosine));
        assert_eq!(LrSchedule::parse("constant"), Some(LrSchedule::Constant));
        assert_eq!(LrSchedule::parse("step"), None);
    }
}
