//! Unit tests of the simulated autopilot as a whole.

use super::*;

#[test]
fn ekf_noise_is_centimetres_and_smooth() {
    let mut ap = Autopilot::new(AutopilotConfig::default(), SimRng::new(9));
    let truth = TruthState::default();
    let mut out = Vec::new();
    let (mut max, mut max_step) = (0.0f64, 0.0f64);
    let mut prev = 0.0;
    for k in 1..=40_000u64 {
        ap.tick(k * 2500, &truth, &ImuReading::default(), &mut out);
        out.clear();
        let x = ap.est_offset_ned_m()[0];
        max = max.max(x.abs());
        max_step = max_step.max((x - prev).abs());
        prev = x;
    }
    assert!(max < 0.15 && max > 0.005, "{max}");
    assert!(max_step < 2e-4, "{max_step}");
}
