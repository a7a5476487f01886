//! The daemon against the simulator's PX4 mode (EKF2 fuses EV whenever it arrives): no VPE while GNSS is good, EV from the loss to the recovery, then none again (issue 14 item 7).

use crate::common;

use common::ConstantVelocity;
use quadposnet::engine::{Engine, EngineConfig};
use quadposnet::mav::decode::Addressing;
use quadposnet::sim::autopilot::{mode, AutopilotConfig, Flavor, Interval};
use quadposnet::sim::lockstep::Lockstep;
use quadposnet::sim::vehicle::{VehicleGains, VehicleLimits};
use quadposnet::sim::{Scenario, Sim, SimConfig};

const IDS: Addressing = Addressing {
    vehicle_system_id: 1,
    vehicle_component_id: 1,
    our_system_id: 1,
    our_component_id: 197,
};

fn px4_hover(outage: Interval) -> Lockstep {
    let sim = Sim::new(
        SimConfig {
            autopilot: AutopilotConfig {
                flavor: Flavor::Px4,
                gps_outages: vec![outage],
                ..Default::default()
            },
            ..Default::default()
        },
        Scenario::Vehicle {
            start_pos_ned_m: [3.0, -2.0, -10.0],
            start_yaw_rad: 0.5,
            limits: VehicleLimits::default(),
            gains: VehicleGains::default(),
        },
    );
    let engine = Engine::new(
        EngineConfig::default(),
        Some(Box::new(ConstantVelocity::new([0.0; 3]))),
    );
    Lockstep::new(sim, engine, IDS)
}

#[test]
fn on_px4_ekf2_gets_no_echo_while_gnss_is_good_and_ev_only_from_the_loss_to_the_recovery() {
    let mut ls = px4_hover(Interval {
        start_s: 10.0,
        end_s: 25.0,
    });
    // (second, VPEs the autopilot received so far, VPEs EKF2 fused beside GNSS so far)
    let mut per_s: Vec<(u64, u64, u64)> = Vec::new();
    let mut record = |sim: &Sim, _: &quadposnet::engine::Engine| {
        let ap = sim.autopilot();
        per_s.push((
            sim.t_us() / 1_000_000,
            ap.vpe_stats().count,
            ap.px4_ev_fused_with_gnss(),
        ));
    };
    ls.run_until(10_000_000, &mut record);
    // tracking: the VPE would be EKF2's own LOCAL_POSITION_NED, fused as if independent
    assert_eq!(
        ls.sim.autopilot().vpe_stats().count,
        0,
        "VPE while GNSS good"
    );
    assert_eq!(ls.sim.autopilot().px4_ev_fused_with_gnss(), 0);
    ls.run_until(45_000_000, &mut record);
    // EV starts within the loss detection (≤ 1.5 s) and carries the outage
    let first = per_s.iter().find(|p| p.1 > 0).expect("no VPE at all").0;
    assert!((10..=12).contains(&first), "first VPE in second {first}");
    let at = |s: u64| per_s.iter().find(|p| p.0 == s).unwrap();
    assert!(at(25).1 - at(12).1 > 350, "{:?} → {:?}", at(12), at(25));
    // EV held the vehicle: no failsafe, and the EKF stayed on the (perfect) dead reckoning
    assert_eq!(ls.sim.autopilot().mode(), mode::GUIDED);
    let off = ls.sim.autopilot().est_offset_ned_m();
    assert!(off[0].hypot(off[1]) < 1.0, "EKF − truth {off:?}");
    // after the recovery (3 s hold, then the blend) the VPE stops: GNSS alone again
    let stop = per_s
        .iter()
        .find(|p| p.0 > 25 && p.1 == per_s.last().unwrap().1)
        .expect("the VPE never stopped")
        .0;
    assert!(stop <= 35, "VPE until second {stop}");
    // EV beside GNSS only during the recovery hold and blend, never after
    let beside = ls.sim.autopilot().px4_ev_fused_with_gnss();
    assert!(beside < 30 * 10, "{beside} VPEs fused beside GNSS");
    assert_eq!(at(40).2, at(44).2);
}
