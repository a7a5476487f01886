//! Checks that the committed models still give the recorded RMSE on the real data.
//!
//! Needs the shared data folder: `$QUADPOSNET_SHARED/data`, default
//! `<repo>/../shared/data`. Without it the tests print SKIPPED and pass.
//! The fast test (default `cargo test`) evaluates the seed-0 models on the first test
//! trajectory of each dataset; the full check is `#[ignore]`d (run it with
//! `scripts/eval.sh`, or `cargo test --release --test models models_shared:: -- --ignored`).
//! Tolerance: inference is deterministic, so recorded and recomputed RMSE must agree to
//! 1e-3 m (they normally agree to ~1e-9).

use std::path::{Path, PathBuf};

use quadposnet::dataset::ansfl::{ImuIndex, STACK_IMUS};
use quadposnet::dataset::split::{load_stacked_sessions, load_trajectories, SplitFile};
use quadposnet::dataset::DatasetId;
use quadposnet::eval::{
    eval, evaluate_members, evaluate_regressor, model_path, seeds_present, Arch, EvalArgs, Method,
};
use quadposnet::nn::TractRegressor;

const TOL_M: f64 = 1e-3;

fn shared_data() -> Option<PathBuf> {
    let d = quadposnet::eval::default_data_root();
    if d.join("mimu_qdr_outdoor").is_dir() && d.join("nanobench_crazyflie").is_dir() {
        Some(d)
    } else {
        eprintln!(
            "SKIPPED: needs the shared datasets at {} (set QUADPOSNET_SHARED to the folder holding data/)",
            d.display()
        );
        None
    }
}

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
}

fn check(data: &Path, seeds: u64, all_trajs: bool) {
    let sf = SplitFile::load(&models().join("split.toml")).unwrap();
    for ds in DatasetId::ALL {
        let split = sf.get(ds);
        let names: Vec<String> = if all_trajs {
            split.test.clone()
        } else {
            split.test[..1].to_vec()
        };
        let trajs = load_trajectories(data, ds, split, &names, ImuIndex::default()).unwrap();
        for arch in [Arch::Sh, Arch::Mh, Arch::QuadNet] {
            for seed in seeds_present(&models(), ds, Method::ned(arch), seeds) {
                let f = model_path(&models(), ds, Method::ned(arch), seed);
                let mut reg = TractRegressor::load(&f).unwrap_or_else(|e| panic!("{e}"));
                let m = reg.meta().metrics.clone().expect("sidecar has metrics");
                let res = evaluate_regressor(&mut reg, &trajs).unwrap();
                for r in res {
                    let k = m
                        .test_trajectories
                        .iter()
                        .position(|t| *t == r.name)
                        .unwrap_or_else(|| panic!("{}: {} not recorded", f.display(), r.name));
                    let rec = m.test_rmse_per_traj_m[k];
                    assert!(
                        (r.rmse_m - rec).abs() < TOL_M,
                        "{} on {}: RMSE {:.4} m, recorded {:.4} m",
                        f.display(),
                        r.name,
                        r.rmse_m,
                        rec
                    );
                }
            }
        }
    }
}

/// Every other committed D2/D3/Crazyflie model (heading-frame, `-nll`) against its recorded
/// metrics (a stacked-channel `-stack` model on the test runs loaded with all its DOTs).
fn check_other_models(data: &Path) {
    let sf = SplitFile::load(&models().join("split.toml")).unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(models())
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            p.extension().is_some_and(|x| x == "onnx")
                && ["d2-", "d3-", "cf-"].iter().any(|d| name.starts_with(d))
                && (name.contains("-heading") || name.contains("-nll") || name.contains("-ctx"))
        })
        .collect();
    files.sort();
    assert!(
        !files.is_empty(),
        "no heading-frame or -nll models committed"
    );
    for f in files {
        let mut reg = TractRegressor::load(&f).unwrap_or_else(|e| panic!("{e}"));
        let ds = DatasetId::parse(&reg.meta().dataset).expect("known dataset");
        let split = sf.get(ds);
        let m = reg.meta().metrics.clone().expect("metrics");
        let res = if reg.meta().imus() > 1 {
            let runs = load_stacked_sessions(data, ds, split, &split.test, &STACK_IMUS).unwrap();
            runs.iter()
                .map(|r| {
                    evaluate_members(
                        std::slice::from_mut(&mut reg),
                        &r.iter().collect::<Vec<_>>(),
                    )
                })
                .collect::<Result<Vec<_>, _>>()
                .unwrap()
        } else {
            let trajs =
                load_trajectories(data, ds, split, &split.test, ImuIndex::default()).unwrap();
            evaluate_regressor(&mut reg, &trajs).unwrap()
        };
        assert_eq!(res.len(), m.test_rmse_per_traj_m.len(), "{}", f.display());
        for (r, rec) in res.iter().zip(&m.test_rmse_per_traj_m) {
            assert!(
                (r.rmse_m - rec).abs() < TOL_M,
                "{} on {}: {:.4} vs recorded {:.4}",
                f.display(),
                r.name,
                r.rmse_m,
                rec
            );
        }
    }
}

#[test]
fn seed0_models_reproduce_recorded_rmse_on_first_test_trajectory() {
    if let Some(d) = shared_data() {
        check(&d, 1, false);
    }
}

#[test]
#[ignore = "full reproduction (every committed model × all test trajectories + table); run scripts/eval.sh"]
fn all_committed_models_reproduce_recorded_rmse_and_table() {
    let Some(d) = shared_data() else { return };
    check(&d, 5, true);
    check_other_models(&d);
    let out = tempfile::tempdir().unwrap();
    // the command of scripts/eval.sh that writes models/results.md
    let r = eval(&EvalArgs {
        datasets: DatasetId::ALL.to_vec(),
        archs: ["quadnet", "sh", "mh", "mh-heading"]
            .iter()
            .map(|m| Method::parse(m).unwrap())
            .collect(),
        seeds: 5,
        models_dir: models(),
        data_root: d,
        out_dir: out.path().to_path_buf(),
        only: vec![],
    })
    .unwrap();
    let committed = std::fs::read_to_string(models().join("results.md")).unwrap();
    assert_eq!(
        r.markdown, committed,
        "models/results.md differs from a fresh evaluation"
    );
}
