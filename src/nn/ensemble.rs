//! A seed ensemble behind the engine's regressor seam: several models of one contract (same
//! window, rate, frame and IMU) run on every window; the answer is their mean, and their
//! spread is the prediction's own σ (issue 12 item 3). Members with a learned σ (the optional
//! log-variance output) add it: σ² = mean of the members' σ² + spread² (the law of total
//! variance over an equally weighted mixture).
//!
//! Members are loaded and checked like any model; they must agree on everything the engine
//! relies on, else loading fails naming the member that differs.

use crate::engine::model_fit::TrainedOn;
use crate::engine::ood::InputStats;
use crate::engine::regressor::{
    ImuWindow, OutputFrame, Prediction, Regressor, RegressorError, WindowSpec,
};
use crate::nn::{ModelError, TractRegressor};
use std::path::{Path, PathBuf};

/// Two or more models whose answers are averaged.
pub struct Ensemble {
    members: Vec<TractRegressor>,
}

impl std::fmt::Debug for Ensemble {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ensemble")
            .field("members", &self.members.len())
            .finish()
    }
}

impl Ensemble {
    /// Load every model of `paths` (each with its sidecar) and check they share one contract.
    pub fn load(paths: &[PathBuf]) -> Result<Self, ModelError> {
        let members: Vec<TractRegressor> = paths
            .iter()
            .map(|p| TractRegressor::load(p).and_then(TractRegressor::for_engine))
            .collect::<Result<_, _>>()?;
        Self::new(members, paths)
    }

    fn new(members: Vec<TractRegressor>, paths: &[PathBuf]) -> Result<Self, ModelError> {
        let Some(first) = members.first() else {
            return Err(ModelError::Meta {
                path: PathBuf::new(),
                msg: "an ensemble needs at least one model".into(),
            });
        };
        let key = |m: &TractRegressor| {
            let meta = m.meta();
            (
                m.spec(),
                m.output_frame(),
                meta.imu.clone(),
                meta.input_frame.clone(),
            )
        };
        let k0 = key(first);
        for (m, p) in members.iter().zip(paths).skip(1) {
            let k = key(m);
            if k != k0 {
                return Err(ModelError::Mismatch {
                    path: p.clone(),
                    msg: format!(
                        "ensemble member differs from {}: window/stride/rate {:?}, frame {:?}, \
                         IMU {} ({:?}, {:?}, {} expected)",
                        paths
                            .first()
                            .map(|p| p.display().to_string())
                            .unwrap_or_default(),
                        k.0,
                        k.1,
                        k.2,
                        k0.0,
                        k0.1,
                        k0.2
                    ),
                });
            }
        }
        Ok(Self { members })
    }

    /// The members.
    pub fn members(&self) -> &[TractRegressor] {
        &self.members
    }

    /// The first member's file (the ensemble's name in logs).
    pub fn first_path(&self) -> Option<&Path> {
        self.members.first().map(|m| m.path())
    }
}

/// Mean and per-axis standard deviation (population) of the members' answers.
pub fn mean_and_spread(dps: &[[f64; 3]]) -> Option<([f64; 3], [f64; 3])> {
    if dps.is_empty() {
        return None;
    }
    let n = dps.len() as f64;
    let mean: [f64; 3] = std::array::from_fn(|k| dps.iter().map(|d| d[k]).sum::<f64>() / n);
    let sd: [f64; 3] = std::array::from_fn(|k| {
        (dps.iter().map(|d| (d[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt()
    });
    Some((mean, sd))
}

/// The combined prediction of several members (or of one model on several IMUs): the mean
/// Δp, and σ² = mean of the members' own σ² (when every member has one) + their spread².
/// A single member without its own σ gives none.
pub fn combine(preds: &[Prediction]) -> Option<Prediction> {
    let dps: Vec<[f64; 3]> = preds.iter().map(|p| p.dp_m).collect();
    let (mean, sd) = mean_and_spread(&dps)?;
    let own: Option<Vec<[f64; 3]>> = preds.iter().map(|p| p.sigma_m).collect();
    let n = preds.len() as f64;
    let sigma_m = match own {
        Some(s) => Some(std::array::from_fn(|k| {
            (s.iter().map(|v| v[k] * v[k]).sum::<f64>() / n + sd[k] * sd[k]).sqrt()
        })),
        None => (preds.len() > 1).then_some(sd),
    };
    Some(Prediction {
        dp_m: mean,
        sigma_m,
    })
}

impl Regressor for Ensemble {
    fn spec(&self) -> WindowSpec {
        self.members[0].spec()
    }

    fn output_frame(&self) -> OutputFrame {
        self.members[0].output_frame()
    }

    fn predict(&mut self, window: &ImuWindow) -> Result<Prediction, RegressorError> {
        let mut preds = Vec::with_capacity(self.members.len());
        for m in &mut self.members {
            preds.push(m.predict(window)?);
        }
        let p = combine(&preds).ok_or(RegressorError::NonFinite)?;
        if !p
            .dp_m
            .iter()
            .chain(p.sigma_m.iter().flatten())
            .all(|v| v.is_finite())
        {
            return Err(RegressorError::NonFinite);
        }
        Ok(p)
    }

    fn trained_on(&self) -> Option<TrainedOn> {
        self.members[0].trained_on()
    }

    fn input_stats(&self) -> Option<InputStats> {
        self.members[0].input_stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_spread_of_three() {
        let (m, s) = mean_and_spread(&[[1.0, 0.0, 2.0], [3.0, 0.0, 2.0], [2.0, 3.0, 2.0]]).unwrap();
        assert_eq!(m, [2.0, 1.0, 2.0]);
        assert!((s[0] - (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s[1] - 2.0f64.sqrt()).abs() < 1e-12);
        assert_eq!(s[2], 0.0);
        assert!(mean_and_spread(&[]).is_none());
    }

    #[test]
    fn combine_adds_own_sigma_to_the_spread_only_when_every_member_has_one() {
        let p = |x: f64, s: Option<f64>| Prediction {
            dp_m: [x, 0.0, 0.0],
            sigma_m: s.map(|s| [s; 3]),
        };
        // spread 1 (population), own σ 3 and 3 → sqrt(9 + 1)
        let c = combine(&[p(1.0, Some(3.0)), p(3.0, Some(3.0))]).unwrap();
        assert_eq!(c.dp_m[0], 2.0);
        assert!((c.sigma_m.unwrap()[0] - 10f64.sqrt()).abs() < 1e-12);
        assert!((c.sigma_m.unwrap()[1] - 3.0).abs() < 1e-12);
        // one member without its own σ: the spread only
        let c = combine(&[p(1.0, Some(3.0)), p(3.0, None)]).unwrap();
        assert!((c.sigma_m.unwrap()[0] - 1.0).abs() < 1e-12);
        // a single plain model: no σ; a single model with its own: that σ
        assert_eq!(combine(&[p(1.0, None)]).unwrap().sigma_m, None);
        assert_eq!(
            combine(&[p(1.0, Some(2.0))]).unwrap().sigma_m,
            Some([2.0; 3])
        );
    }
}
