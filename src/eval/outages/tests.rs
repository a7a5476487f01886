//! The outage rule, the FC clock and the statistics against hand-made flights.

use super::results::quantile_abs;
use super::*;

/// Record time runs at 1/8 of FC time (speed-up 8), FC starts at 40 s.
fn clock8() -> FcClock {
    let pairs: Vec<(u64, u64)> = (0..=400)
        .map(|k| (k * 100_000, 40_000_000 + k * 800_000))
        .collect();
    FcClock::new(&pairs).unwrap()
}

#[test]
fn fc_clock_maps_both_ways_and_skips_a_reboot() {
    let c = clock8();
    assert!((c.fc_s(1_000_000) - 48.0).abs() < 1e-9);
    assert_eq!(c.record_us(48.0), 1_000_000);
    // a reboot: only what follows it counts
    let mut pairs = vec![(0, 500_000_000), (100_000, 500_100_000)];
    pairs.extend((0..10u64).map(|k| (200_000 + k * 100_000, k * 100_000)));
    let c = FcClock::new(&pairs).unwrap();
    assert!((c.fc_s(300_000) - 0.1).abs() < 1e-9);
    assert!(FcClock::new(&[(0, 1)]).is_none());
}

/// Airborne (12 m) from FC 60 s to 220 s; GNSS reports every FC 0.8 s.
/// GNSS reports and heights of a test flight.
type Logs = (Vec<(u64, bool)>, Vec<(u64, f64)>);

fn flight(outage_fc: Option<(f64, f64)>) -> Logs {
    let c = clock8();
    let mut gnss = Vec::new();
    let mut h = Vec::new();
    for k in 0..=400u64 {
        let t = k * 100_000;
        let fc = c.fc_s(t);
        let lost = outage_fc.is_some_and(|(a, b)| fc >= a && fc < b);
        gnss.push((t, !lost));
        h.push((
            t,
            if (60.0..=220.0).contains(&fc) {
                12.0
            } else {
                0.0
            },
        ));
    }
    (gnss, h)
}

#[test]
fn healthy_flight_gets_simulated_outages_that_fit() {
    let (g, h) = flight(None);
    let p = plan_flight(&OutageRule::default(), &clock8(), &g, &h);
    let (a, b) = p.usable_fc_s.unwrap();
    assert!(
        (a - 70.0).abs() < 1e-6 && (b - 210.0).abs() < 1e-6,
        "{a} {b}"
    );
    assert!(p.outages.iter().all(|o| o.kind == OutageKind::Simulated));
    assert!(p
        .outages
        .iter()
        .all(|o| o.start_fc_s >= a && o.start_fc_s + o.duration_s <= b));
    let n = |d: f64| p.outages.iter().filter(|o| o.duration_s == d).count();
    // span 140 s: starts at 84, 112, 140, 168
    assert_eq!((n(30.0), n(60.0), n(120.0)), (4, 3, 1));
}

#[test]
fn flight_with_a_real_outage_gets_only_that_one() {
    let (g, h) = flight(Some((100.0, 140.0)));
    let p = plan_flight(&OutageRule::default(), &clock8(), &g, &h);
    assert_eq!(p.outages.len(), 1);
    let o = p.outages[0];
    assert_eq!(o.kind, OutageKind::Real);
    // reports every 0.8 s of FC: the first lost at 100.0, the last lost at 139.2
    assert!((o.start_fc_s - 100.0).abs() < 0.01, "{o:?}");
    assert!((o.duration_s - 39.2).abs() < 0.01, "{o:?}");
    // a blip shorter than min_real_s is not an outage, and no simulated ones either
    let (g, h) = flight(Some((100.0, 101.0)));
    let p = plan_flight(&OutageRule::default(), &clock8(), &g, &h);
    assert!(p.outages.is_empty(), "{:?}", p.outages);
    // never airborne: nothing
    let (g, _) = flight(None);
    let flat: Vec<(u64, f64)> = g.iter().map(|x| (x.0, 0.5)).collect();
    let p = plan_flight(&OutageRule::default(), &clock8(), &g, &flat);
    assert!(p.usable_fc_s.is_none() && p.outages.is_empty());
}

#[test]
fn baselines_and_distributions() {
    // truth went 30 m north; the last velocity said 1 m/s east for 40 s
    let (hp, hv) = hold_baselines([30.0, 0.0], [0.0, 1.0], 40.0);
    assert!((hp - 30.0).abs() < 1e-9 && (hv - 50.0).abs() < 1e-9);
    let d = Dist::of(&[5.0, 1.0, 3.0, 2.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.0]).unwrap();
    assert_eq!((d.median, d.p90, d.worst), (5.5, 9.0, 10.0));
    assert!(Dist::of(&[]).is_none());
    let r = |set: &str, kind, d, fin: Option<f64>, ekf| OutageResult {
        set: set.into(),
        flight: "f".into(),
        kind,
        start_fc_s: 0.0,
        duration_s: d,
        log_s: (0.0, 1.0),
        final_m: fin,
        ekf_m: ekf,
        hold_position_m: 10.0,
        hold_velocity_m: 20.0,
        truth_path_m: 50.0,
        z_final: fin.map(|f| [f / 5.0, -0.5]),
        sigma_final_m: fin.map(|_| 5.0),
        cover: SigmaCover::of(&[[0.5, -1.5], [2.5, 0.0]]),
    };
    let rows = summarise(&[
        r("val", OutageKind::Simulated, 60.0, Some(4.0), None),
        r("val", OutageKind::Simulated, 30.0, Some(2.0), None),
        r("test", OutageKind::Real, 40.0, Some(5.0), Some(50.0)),
        r("val", OutageKind::Simulated, 30.0, None, None),
    ]);
    let names: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r.set.as_str(), r.class.as_str()))
        .collect();
    assert_eq!(
        names,
        [
            ("test", "real"),
            ("val", "simulated 30 s"),
            ("val", "simulated 60 s")
        ]
    );
    assert!((rows[0].ratio_ekf.unwrap().median - 0.1).abs() < 1e-12);
    assert!((rows[0].ratio_hold_position.unwrap().worst - 0.5).abs() < 1e-12);
    // a missing estimate counts as the worst
    assert_eq!(rows[1].missing, 1);
    assert!(rows[1].final_m.unwrap().worst.is_infinite());
    let md = summary_markdown(&rows);
    assert!(
        md.contains("| test | real | 1 | 5.0 / 5.0 / 5.0 | 0.10 / 0.10 / 0.10 |"),
        "{md}"
    );
    assert!(md.contains("2 (1 without an estimate)"), "{md}");
    // σ coverage: the real outage ended at z = (1.0, −0.5), both within 1σ; over the
    // outage 2 of 4 axis errors within 1σ, 3 of 4 within 2σ
    assert_eq!(
        rows[0].cover_final,
        SigmaCover {
            n: 2,
            within_1: 2,
            within_2: 2
        }
    );
    assert_eq!(rows[0].cover_all.shares(), Some((0.5, 0.75)));
    assert_eq!(rows[0].sigma_scale_68, Some(1.0));
    // val 30 s: one outage scored (z 0.4, −0.5), one without an estimate (not counted)
    assert_eq!(rows[1].cover_final.n, 2);
    let cm = coverage_markdown(&rows);
    assert!(
        cm.contains("| test | real | 1 | 5.0 / 5.0 / 5.0 | 100 % / 100 % | 50 % / 75 % | 1.00 |"),
        "{cm}"
    );
}

#[test]
fn sigma_cover_counts_both_axes() {
    let c = SigmaCover::of(&[[0.0, 1.0], [-1.01, 2.0], [3.0, -2.01]]);
    assert_eq!((c.n, c.within_1, c.within_2), (6, 2, 4));
    assert!(SigmaCover::default().shares().is_none());
    assert_eq!(quantile_abs(&[-3.0, 1.0, 2.0], 0.683), Some(3.0));
    assert_eq!(quantile_abs(&[-3.0, 1.0, 2.0, 0.5], 0.5), Some(1.0));
}
