//! The committed, deterministic train/validation/test split per dataset (`models/split.toml`).

use std::collections::BTreeSet;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{ansfl, crazyflie, DatasetError, Trajectory};

/// Datasets the pipeline knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DatasetId {
    /// ANSFL `Vertical/` (the paper's D2), 120 Hz, window 120 / stride 60.
    D2,
    /// ANSFL `Horizontal/` (the paper's D3), 120 Hz, window 120 / stride 60.
    D3,
    /// NanoBench Crazyflie (stand-in for the paper's D4/D5), 100 Hz, window 100 / stride 50.
    Cf,
}

impl DatasetId {
    /// All datasets, in table order.
    pub const ALL: [DatasetId; 3] = [DatasetId::D2, DatasetId::D3, DatasetId::Cf];

    /// Parses `d2`, `d3`, `cf` (also `crazyflie`).
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "d2" | "vertical" => Some(DatasetId::D2),
            "d3" | "horizontal" => Some(DatasetId::D3),
            "cf" | "crazyflie" | "nanobench" => Some(DatasetId::Cf),
            _ => None,
        }
    }
    /// Short name used in file names.
    pub fn as_str(self) -> &'static str {
        match self {
            DatasetId::D2 => "d2",
            DatasetId::D3 => "d3",
            DatasetId::Cf => "cf",
        }
    }
    /// Human label as in the paper's tables.
    pub fn label(self) -> &'static str {
        match self {
            DatasetId::D2 => "D2 Vertical (outdoor, ANSFL)",
            DatasetId::D3 => "D3 Horizontal (outdoor, ANSFL)",
            DatasetId::Cf => "Crazyflie NanoBench (indoor stand-in for D4/D5)",
        }
    }
    /// True for vertical-plane motion (plots x–z), false for horizontal (plots x–y).
    pub fn is_vertical(self) -> bool {
        matches!(self, DatasetId::D2)
    }
}

/// A trajectory left out of every set, with the reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Excluded {
    pub name: String,
    pub reason: String,
}

/// One dataset's split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// Folder under `shared/data/`.
    pub root: String,
    /// Sample rate of the windows.
    pub rate_hz: f64,
    /// Samples per window.
    pub window: usize,
    /// Samples between window starts during training.
    pub stride: usize,
    /// Training trajectories (includes `val`).
    pub train: Vec<String>,
    /// Subset of `train` held out of gradient steps for early stopping.
    pub val: Vec<String>,
    /// Test trajectories, never seen in training.
    pub test: Vec<String>,
    /// Left out with a reason.
    #[serde(default)]
    pub excluded: Vec<Excluded>,
}

/// The split file: one [`Split`] per dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitFile {
    pub d2: Split,
    pub d3: Split,
    pub cf: Split,
}

impl SplitFile {
    /// Reads and checks a split file.
    pub fn load(path: &Path) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let f: SplitFile = toml::from_str(&text).map_err(|e| DatasetError::BadFile {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
        for id in DatasetId::ALL {
            f.get(id).check().map_err(|m| {
                DatasetError::Split(format!("{}: {}: {m}", path.display(), id.as_str()))
            })?;
        }
        Ok(f)
    }
    /// The split of one dataset.
    pub fn get(&self, id: DatasetId) -> &Split {
        match id {
            DatasetId::D2 => &self.d2,
            DatasetId::D3 => &self.d3,
            DatasetId::Cf => &self.cf,
        }
    }
}

impl Split {
    /// Disjointness and containment checks.
    pub fn check(&self) -> Result<(), String> {
        let train: BTreeSet<_> = self.train.iter().collect();
        let test: BTreeSet<_> = self.test.iter().collect();
        if train.len() != self.train.len() || test.len() != self.test.len() {
            return Err("duplicate trajectory name".into());
        }
        if let Some(t) = train.intersection(&test).next() {
            return Err(format!("{t} is in both train and test"));
        }
        if let Some(v) = self.val.iter().find(|v| !train.contains(v)) {
            return Err(format!("val trajectory {v} is not in train"));
        }
        if let Some(e) = self
            .excluded
            .iter()
            .find(|e| train.contains(&e.name) || test.contains(&e.name))
        {
            return Err(format!("excluded trajectory {} is also used", e.name));
        }
        if self.window == 0 || self.stride == 0 || self.rate_hz <= 0.0 {
            return Err("window, stride and rate_hz must be positive".into());
        }
        Ok(())
    }
    /// Train trajectories not in `val` (the ones gradient steps see).
    pub fn fit(&self) -> Vec<String> {
        self.train
            .iter()
            .filter(|t| !self.val.contains(t))
            .cloned()
            .collect()
    }
}

/// Loads named trajectories of a dataset from `data_root` (the `shared/data` folder).
pub fn load_trajectories(
    data_root: &Path,
    id: DatasetId,
    split: &Split,
    names: &[String],
    imu: ansfl::ImuIndex,
) -> Result<Vec<Trajectory>, DatasetError> {
    let root = data_root.join(&split.root);
    names
        .iter()
        .map(|n| match id {
            DatasetId::D2 | DatasetId::D3 => ansfl::load(&root, n, imu),
            DatasetId::Cf => crazyflie::load(&root, n),
        })
        .collect()
}

/// [`load_trajectories`] for stacked-channel models (issue 17): each run with all of `imus`
/// at once ([`ansfl::load_stacked`]), one `Vec` (one trajectory per IMU) per run. ANSFL only.
pub fn load_stacked_sessions(
    data_root: &Path,
    id: DatasetId,
    split: &Split,
    names: &[String],
    imus: &[ansfl::ImuIndex],
) -> Result<Vec<Vec<Trajectory>>, DatasetError> {
    if !matches!(id, DatasetId::D2 | DatasetId::D3) {
        return Err(DatasetError::Split(format!(
            "{}: stacking IMUs is for the ANSFL sets (d2, d3), which record several DOTs",
            id.as_str()
        )));
    }
    let root = data_root.join(&split.root);
    names
        .iter()
        .map(|n| ansfl::load_stacked(&root, n, imus))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s() -> Split {
        Split {
            root: "x".into(),
            rate_hz: 100.0,
            window: 100,
            stride: 50,
            train: vec!["a".into(), "b".into(), "c".into()],
            val: vec!["c".into()],
            test: vec!["d".into()],
            excluded: vec![],
        }
    }

    #[test]
    fn overlap_between_train_and_test_is_rejected() {
        let mut sp = s();
        sp.test.push("a".into());
        assert!(sp.check().unwrap_err().contains("both"));
        let mut sp = s();
        sp.val = vec!["d".into()];
        assert!(sp.check().is_err());
        assert!(s().check().is_ok());
        assert_eq!(s().fit(), vec!["a".to_string(), "b".to_string()]);
    }
}
