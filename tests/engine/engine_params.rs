//! The parameter protocol inside the engine: writes that change what the engine does next,
//! and writes it must refuse, on scripted flights (no I/O).

use crate::common::{straight_flight, ConstantVelocity};
use quadposnet::engine::event::Event;
use quadposnet::engine::flight::FlightConfig;
use quadposnet::engine::types::{CommandIn, Input, Output, ParamIn, ParamRequest};
use quadposnet::engine::{Engine, EngineConfig, RecoveryPolicy};

const T0: u64 = 1_700_000_000_000_000;

fn set(name: &str, value: f32) -> Input {
    Input::Param(ParamIn {
        from_system: 255,
        from_component: 190,
        request: ParamRequest::Set {
            name: name.into(),
            value,
        },
        signed: false,
    })
}

fn run(cfg: EngineConfig, mut inputs: Vec<(u64, Input)>) -> Vec<(u64, Output)> {
    inputs.sort_by_key(|(t, _)| *t);
    let mut e = Engine::new(cfg, Some(Box::new(ConstantVelocity::new([3.0, 0.0, 0.0]))));
    let mut all = Vec::new();
    let mut out = Vec::new();
    for (t, i) in &inputs {
        e.step(*t, i, &mut out);
        all.extend(out.drain(..).map(|o| (*t, o)));
    }
    all
}

fn value_at(outputs: &[(u64, Output)], at_us: u64, param: &str) -> Vec<f32> {
    outputs
        .iter()
        .filter(|(t, _)| *t == at_us)
        .filter_map(|(_, o)| match o {
            Output::ParamValue { name, value, .. } if name == param => Some(*value),
            _ => None,
        })
        .collect()
}

#[test]
fn holding_for_approval_a_recovery_parameter_of_blend_switches_back() {
    // GNSS lost 10–30 s; recovery "hold" waits for the operator, who sets QPN_RECOVERY = 0
    let mut inputs = straight_flight(60.0, 3.0, |t| !(10.0..30.0).contains(&t), false);
    let at = T0 + 45_000_000;
    inputs.push((at, set("QPN_RECOVERY", 0.0)));
    let cfg = EngineConfig {
        recovery: RecoveryPolicy::Hold,
        ..EngineConfig::default()
    };
    let out = run(cfg, inputs);
    let back_to_gps: Vec<u64> = out
        .iter()
        .filter_map(|(t, o)| match o {
            Output::Command(c) if c.command == 42007 && c.params[0] == 1.0 => Some(*t),
            _ => None,
        })
        .filter(|t| *t > T0 + 10_000_000)
        .collect();
    assert!(
        back_to_gps.first().is_some_and(|t| *t >= at),
        "switched back before the operator's word: {back_to_gps:?}"
    );
    assert!(
        !back_to_gps.is_empty(),
        "the parameter did not release the hold"
    );
    assert_eq!(value_at(&out, at, "QPN_RECOVERY"), vec![0.0]);
}

#[test]
fn the_trajectory_is_not_changed_under_a_flight_nor_by_a_stranger() {
    let cmd = Input::Command(CommandIn {
        from_system: 255,
        from_component: 190,
        command: 31011,
        params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        signed: false,
    });
    let mut inputs = straight_flight(12.0, 0.0, |_| true, true);
    let (before, during) = (T0 + 4_000_000, T0 + 6_000_000);
    let stranger = T0 + 3_000_000;
    inputs.push((stranger, {
        let Input::Param(mut p) = set("QPN_TRAJ_AMP_M", 1.0) else {
            unreachable!()
        };
        p.from_system = 42;
        Input::Param(p)
    }));
    inputs.push((before, set("QPN_TRAJ_AMP_M", 1.5)));
    inputs.push((T0 + 5_000_000, cmd));
    inputs.push((during, set("QPN_TRAJ_AMP_M", 0.5)));
    let cfg = EngineConfig {
        flight: FlightConfig {
            enabled: true,
            ..FlightConfig::default()
        },
        ..EngineConfig::default()
    };
    let out = run(cfg, inputs);
    assert_eq!(value_at(&out, stranger, "QPN_TRAJ_AMP_M"), vec![2.0]);
    assert_eq!(value_at(&out, before, "QPN_TRAJ_AMP_M"), vec![1.5]);
    assert_eq!(value_at(&out, during, "QPN_TRAJ_AMP_M"), vec![1.5]);
    let refused: Vec<&str> = out
        .iter()
        .filter_map(|(_, o)| match o {
            Output::Event(Event::ParamRefused { reason, .. }) => Some(reason.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(refused.len(), 2, "{refused:?}");
    assert!(refused[0].contains("unknown sender"), "{refused:?}");
    assert!(refused[1].contains("in progress"), "{refused:?}");
    assert!(
        out.iter().any(|(_, o)| matches!(o, Output::Setpoint(_))),
        "the trajectory flew"
    );
}
