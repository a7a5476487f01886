//! Dataset loaders, windowing and the committed split, on the bundled fixtures
//! (`tests/data/models/`, cut from the real data; see its ATTRIBUTION.md).

use std::path::{Path, PathBuf};

use quadposnet::dataset::ansfl::{self, ImuIndex};
use quadposnet::dataset::split::SplitFile;
use quadposnet::dataset::{crazyflie, make_windows, DatasetError, DatasetId};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/models")
}

#[test]
fn ansfl_fixture_loads_in_frd_si_with_gt_on_every_sample() {
    let root = fixtures().join("mimu_qdr_outdoor");
    let t = ansfl::load(&root, "Horizontal/path_4", ImuIndex::default()).unwrap();
    // 81 GT rows at 10 Hz ↔ 12·80 + 1 IMU rows at 120 Hz.
    assert_eq!(t.len(), 961);
    assert_eq!(t.rate_hz, 120.0);
    // First IMU row: Acc (-1.978, 0.3887, 3.937) m/s², Gyr (44.93, 39.91, 21.13) deg/s, z-up.
    let a = t.acc_frd_mps2[0];
    assert!((a[0] + 1.978_255).abs() < 1e-4 && (a[1] + 0.388_684_7).abs() < 1e-5);
    assert!((a[2] + 3.937_395).abs() < 1e-4, "{a:?}");
    let w = t.gyro_frd_rps[0];
    assert!((w[0] - 44.930_244f32.to_radians()).abs() < 1e-5);
    assert!((w[1] + 39.910_84f32.to_radians()).abs() < 1e-5);
    assert!((w[2] + 21.134_483f32.to_radians()).abs() < 1e-5);
    // GT: row 1 (t = 0.1 s) is (-0.01704983, -0.34598358, ~0) and IMU sample 12 sits on it.
    assert_eq!(t.pos_ned_m[0], [0.0, 0.0, 0.0]);
    assert!((t.pos_ned_m[12][1] + 0.345_983_58).abs() < 1e-9);
    assert!(
        (t.pos_ned_m[6][1] + 0.5 * 0.345_983_58).abs() < 1e-9,
        "linear in between"
    );
    // Over 8 s the mean specific force points down in FRD (≈ −g on z).
    let mz: f32 = t.acc_frd_mps2.iter().map(|a| a[2]).sum::<f32>() / t.len() as f32;
    assert!((-11.5..-8.0).contains(&mz), "mean acc z {mz}");
    // Heading aligned to GT (255.9°) at the start.
    let h0 = 255.9f64.to_radians();
    assert!((quadposnet::dataset::wrap_pi(t.yaw_imu_rad[0] - h0)).abs() < 1e-9);
}

#[test]
fn other_imus_are_selectable() {
    let root = fixtures().join("mimu_qdr_outdoor");
    let t1 = ansfl::load(&root, "Horizontal/path_4", ImuIndex(1)).unwrap();
    let t2 = ansfl::load(&root, "Horizontal/path_4", ImuIndex(2)).unwrap();
    assert_eq!(t1.len(), t2.len());
    assert_ne!(t1.acc_frd_mps2, t2.acc_frd_mps2);
    assert_eq!(t1.pos_ned_m, t2.pos_ned_m);
    let e = ansfl::load(&root, "Horizontal/path_4", ImuIndex(3)).unwrap_err();
    assert!(e.to_string().contains("IMU_3.csv"), "{e}");
}

#[test]
fn time_wrap_glitch_of_vertical_path_21_is_handled_by_row_index() {
    let root = fixtures().join("mimu_qdr_outdoor");
    let t = ansfl::load(&root, "Vertical/path_21", ImuIndex::default()).unwrap();
    assert_eq!(t.len(), 12 * 70 + 1);
    // Windows straddling data row 680 are ordinary.
    let w = make_windows(&[&t], 120, 60);
    assert_eq!(w.count(), (841 - 120 - 1) / 60 + 1);
}

#[test]
fn bad_rows_name_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let src = fixtures().join("mimu_qdr_outdoor/Horizontal/path_4");
    let dst = dir.path().join("Horizontal/path_4");
    std::fs::create_dir_all(&dst).unwrap();
    std::fs::copy(src.join("IMU_1.csv"), dst.join("IMU_1.csv")).unwrap();
    let gt = std::fs::read_to_string(src.join("GT.csv")).unwrap();
    let mut lines: Vec<&str> = gt.lines().collect();
    lines[10] = "0.9,oops,3.2,255,-27,-14,17.3,0,0";
    std::fs::write(dst.join("GT.csv"), lines.join("\n")).unwrap();
    let e = ansfl::load(dir.path(), "Horizontal/path_4", ImuIndex::default()).unwrap_err();
    assert!(matches!(e, DatasetError::BadRow { line: 11, .. }), "{e:?}");
    let s = e.to_string();
    assert!(s.contains("GT.csv:11:") && s.contains("oops"), "{s}");
}

#[test]
fn crazyflie_fixture_is_resampled_to_100_hz_in_ned() {
    let root = fixtures().join("nanobench_crazyflie");
    let t = crazyflie::load(&root, "B2_circle_fast_rep1").unwrap();
    // 501 rows with three 20 ms gaps span 5.03 s → a uniform grid of 504 samples at 100 Hz.
    assert_eq!(t.rate_hz, 100.0);
    assert_eq!(t.len(), 504);
    // Flying at about 1 m: NED down ≈ −1.
    let d = t.pos_ned_m[0][2];
    assert!((-1.3..-0.7).contains(&d), "down {d}");
    let mz: f32 = t.acc_frd_mps2.iter().map(|a| a[2]).sum::<f32>() / t.len() as f32;
    assert!((mz + 9.81).abs() < 1.0, "mean acc z {mz}");
    let w = make_windows(&[&t], 100, 50);
    assert_eq!(w.count(), (t.len() - 101) / 50 + 1);
}

#[test]
fn crazyflie_time_going_backwards_is_an_error_with_line() {
    let dir = tempfile::tempdir().unwrap();
    let text =
        std::fs::read_to_string(fixtures().join("nanobench_crazyflie/B2_circle_fast_rep1.csv"))
            .unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines.swap(20, 21);
    std::fs::write(dir.path().join("x.csv"), lines.join("\n")).unwrap();
    let e = crazyflie::load(dir.path(), "x").unwrap_err();
    assert!(e.to_string().contains("x.csv:22:"), "{e}");
}

#[test]
fn committed_split_matches_the_paper_counts() {
    let sf =
        SplitFile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/split.toml")).unwrap();
    let d3 = sf.get(DatasetId::D3);
    assert_eq!((d3.train.len(), d3.test.len()), (23, 4));
    assert!(d3.test.contains(&"Horizontal/path_4".to_string()));
    let d2 = sf.get(DatasetId::D2);
    assert_eq!((d2.train.len(), d2.test.len()), (26, 4));
    assert_eq!((d3.window, d3.stride, d3.rate_hz), (120, 60, 120.0));
    let cf = sf.get(DatasetId::Cf);
    assert_eq!((cf.window, cf.stride, cf.rate_hz), (100, 50, 100.0));
    assert!(cf
        .excluded
        .iter()
        .any(|e| e.name == "B2_circle_medium_rep3"));
    assert_eq!(cf.train.len() + cf.test.len() + cf.excluded.len(), 27);
}
