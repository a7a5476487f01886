//! The daemon's MAVLink parameters: the field settings a ground station reads and sets on our
//! component (PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET, answered with PARAM_VALUE).
//!
//! Every parameter is a `MAV_PARAM_TYPE_REAL32` (whole numbers for switches and choices), so
//! no autopilot-specific integer encoding (ArduPilot casts, PX4 copies bytes) can misread one.
//! A write is checked (finite, in range, whole where it must be, the trajectory still fits
//! its envelope, nothing changed under a trajectory in flight), applied at once, answered
//! with the new value, said as a STATUSTEXT and reported as [`Event::ParamSet`]. A refused
//! write is answered with the unchanged value and said why. Writes pass the same
//! [`super::authority::CommandPolicy`] as commands; reads are answered to anyone addressing
//! us. Values live as long as the process: `config.toml` holds what survives a restart.

use super::event::Event;
use super::flight::FlightState;
use super::gnss::GnssTransition;
use super::trajectory::{Shape, Trajectory};
use super::types::{Output, ParamIn, ParamRequest, Severity};
use super::{Engine, RecoveryPolicy};

/// Longest parameter name MAVLink carries, bytes.
pub const PARAM_NAME_MAX: usize = 16;

/// One of our parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// `[trajectory] enabled` (0/1).
    TrajEnable,
    /// `[trajectory] shape`: 0 horizontal, 1 vertical.
    TrajShape,
    /// `[trajectory] amplitude_m`.
    TrajAmplitude,
    /// `[trajectory] peak_to_peak_m`.
    TrajPeakToPeak,
    /// `[trajectory] speed_mps`.
    TrajSpeed,
    /// `[trajectory] heading_deg`.
    TrajHeading,
    /// `[trajectory] heading_from_vehicle` (0/1).
    TrajHeadingFromVehicle,
    /// `[trajectory] leg_m`.
    TrajLeg,
    /// `[trajectory] legs`.
    TrajLegs,
    /// `[trajectory] turn_s` with `nose = "track"`; 0 = `nose = "fixed"`.
    TrajTurn,
    /// `[trajectory] allow_in_dead_reckoning` (0/1).
    TrajInDeadReckoning,
    /// `[switching] recovery`: 0 blend, 1 immediate, 2 hold.
    Recovery,
    /// `[switching] blend_mps`.
    BlendSpeed,
    /// GNSS denied to the daemon (0/1): the same as command 31010.
    DenyGnss,
}

/// What a parameter is and which values it takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// The parameter.
    pub param: Param,
    /// Its name on the wire (≤ 16 bytes).
    pub name: &'static str,
    /// Lowest value.
    pub min: f32,
    /// Highest value.
    pub max: f32,
    /// Only whole numbers.
    pub whole: bool,
    /// What it means (for docs and errors).
    pub doc: &'static str,
}

const fn spec(
    param: Param,
    name: &'static str,
    min: f32,
    max: f32,
    whole: bool,
    doc: &'static str,
) -> ParamSpec {
    ParamSpec {
        param,
        name,
        min,
        max,
        whole,
        doc,
    }
}

/// Every parameter, in list order (the `param_index` of PARAM_VALUE).
pub const PARAMS: [ParamSpec; 14] = [
    spec(
        Param::TrajEnable,
        "QPN_TRAJ_ENABLE",
        0.0,
        1.0,
        true,
        "trajectory may fly (0/1)",
    ),
    spec(
        Param::TrajShape,
        "QPN_TRAJ_SHAPE",
        0.0,
        1.0,
        true,
        "0 horizontal, 1 vertical",
    ),
    spec(
        Param::TrajAmplitude,
        "QPN_TRAJ_AMP_M",
        0.0,
        20.0,
        false,
        "amplitude A, m",
    ),
    spec(
        Param::TrajPeakToPeak,
        "QPN_TRAJ_P2P_M",
        0.2,
        1000.0,
        false,
        "peak-to-peak P, m",
    ),
    spec(
        Param::TrajSpeed,
        "QPN_TRAJ_SPD_MPS",
        0.05,
        20.0,
        false,
        "cruise speed, m/s",
    ),
    spec(
        Param::TrajHeading,
        "QPN_TRAJ_HDG_DEG",
        -360.0,
        360.0,
        false,
        "heading from north, deg",
    ),
    spec(
        Param::TrajHeadingFromVehicle,
        "QPN_TRAJ_HDG_VEH",
        0.0,
        1.0,
        true,
        "keep the vehicle's heading (0/1)",
    ),
    spec(
        Param::TrajLeg,
        "QPN_TRAJ_LEG_M",
        1.0,
        10_000.0,
        false,
        "leg length, m",
    ),
    spec(
        Param::TrajLegs,
        "QPN_TRAJ_LEGS",
        1.0,
        1000.0,
        true,
        "legs, back and forth",
    ),
    spec(
        Param::TrajTurn,
        "QPN_TRAJ_TURN_S",
        0.0,
        60.0,
        false,
        "turn at leg ends, s (0 = nose fixed)",
    ),
    spec(
        Param::TrajInDeadReckoning,
        "QPN_TRAJ_IN_DR",
        0.0,
        1.0,
        true,
        "may start while dead reckoning (0/1)",
    ),
    spec(
        Param::Recovery,
        "QPN_RECOVERY",
        0.0,
        2.0,
        true,
        "GNSS return: 0 blend, 1 immediate, 2 hold",
    ),
    spec(
        Param::BlendSpeed,
        "QPN_BLEND_MPS",
        0.05,
        10.0,
        false,
        "blend speed, m/s",
    ),
    spec(
        Param::DenyGnss,
        "QPN_DENY_GNSS",
        0.0,
        1.0,
        true,
        "deny GNSS to the daemon (0/1)",
    ),
];

/// The parameter called `name` (as MAVLink carries it: NUL-padded to 16 bytes), and its index.
pub fn find(name: &str) -> Option<(usize, &'static ParamSpec)> {
    let name = name.trim_end_matches('\0');
    PARAMS.iter().enumerate().find(|(_, s)| s.name == name)
}

fn flag(b: bool) -> f32 {
    if b {
        1.0
    } else {
        0.0
    }
}

impl ParamSpec {
    /// Why `value` cannot be written, if it cannot (before any cross-check).
    pub fn check(&self, value: f32) -> Result<(), String> {
        if !value.is_finite() {
            return Err(format!("{value} is not a number"));
        }
        if value < self.min || value > self.max {
            return Err(format!("{value} outside {}..{}", self.min, self.max));
        }
        if self.whole && value.fract() != 0.0 {
            return Err(format!("{value} is not a whole number"));
        }
        Ok(())
    }
}

impl Engine {
    /// The current value of `p`.
    pub fn param_value(&self, p: Param) -> f32 {
        let f = self.flight.config();
        let t = &f.params;
        match p {
            Param::TrajEnable => flag(f.enabled),
            Param::TrajShape => flag(t.shape == Shape::Vertical),
            Param::TrajAmplitude => t.amplitude_m as f32,
            Param::TrajPeakToPeak => t.peak_to_peak_m as f32,
            Param::TrajSpeed => t.speed_mps as f32,
            Param::TrajHeading => t.heading_rad.to_degrees() as f32,
            Param::TrajHeadingFromVehicle => flag(f.heading_from_vehicle),
            Param::TrajLeg => t.leg_m as f32,
            Param::TrajLegs => t.legs as f32,
            Param::TrajTurn => t.turn_s as f32,
            Param::TrajInDeadReckoning => flag(f.allow_in_dead_reckoning),
            Param::Recovery => match self.cfg.recovery {
                RecoveryPolicy::Blend => 0.0,
                RecoveryPolicy::Immediate => 1.0,
                RecoveryPolicy::Hold => 2.0,
            },
            Param::BlendSpeed => self.nav.blend_mps() as f32,
            Param::DenyGnss => flag(self.gnss.denied()),
        }
    }

    fn push_param_value(&self, index: usize, out: &mut Vec<Output>) {
        let s = &PARAMS[index];
        out.push(Output::ParamValue {
            name: s.name.into(),
            value: self.param_value(s.param),
            index: index as u16,
            count: PARAMS.len() as u16,
        });
    }

    /// Answer a parameter message (the engine's one entry for them).
    pub(super) fn on_param(
        &mut self,
        t_us: u64,
        p: &ParamIn,
        out: &mut Vec<Output>,
    ) -> Vec<GnssTransition> {
        let mut tr = Vec::new();
        match &p.request {
            ParamRequest::List => (0..PARAMS.len()).for_each(|i| self.push_param_value(i, out)),
            ParamRequest::ReadIndex(i) if (*i as usize) < PARAMS.len() => {
                self.push_param_value(*i as usize, out)
            }
            ParamRequest::ReadName(n) => {
                if let Some((i, _)) = find(n) {
                    self.push_param_value(i, out);
                }
            }
            // not ours (e.g. an autopilot parameter broadcast to every component): no answer
            ParamRequest::ReadIndex(_) => {}
            ParamRequest::Set { name, value } => {
                let Some((i, s)) = find(name) else {
                    return tr;
                };
                let result =
                    match self
                        .cfg
                        .commands
                        .check_sender(p.from_system, p.from_component, p.signed)
                    {
                        Err(r) => Err(r.short().to_string()),
                        Ok(()) => s
                            .check(*value)
                            .and_then(|()| self.set_param(t_us, s.param, *value, &mut tr, out)),
                    };
                match result {
                    Ok(()) => {
                        out.push(Output::Event(Event::ParamSet {
                            name: s.name.into(),
                            value: self.param_value(s.param),
                            from_system: p.from_system,
                            from_component: p.from_component,
                        }));
                        self.say(
                            Severity::Notice,
                            format!("QPN: {} = {}", s.name, self.param_value(s.param)),
                        );
                    }
                    Err(reason) => {
                        self.say(
                            Severity::Warning,
                            format!("QPN: {} refused: {reason}", s.name),
                        );
                        out.push(Output::Event(Event::ParamRefused {
                            name: s.name.into(),
                            value: *value,
                            from_system: p.from_system,
                            from_component: p.from_component,
                            reason,
                        }));
                    }
                }
                // the answer to a write is the value now in force, refused or not
                self.push_param_value(i, out);
            }
        }
        tr
    }

    /// Apply a checked value; Err(reason) leaves everything as it was.
    fn set_param(
        &mut self,
        t_us: u64,
        p: Param,
        v: f32,
        tr: &mut Vec<GnssTransition>,
        out: &mut Vec<Output>,
    ) -> Result<(), String> {
        let on = v >= 0.5;
        match p {
            Param::Recovery => {
                let policy = match v as u8 {
                    0 => RecoveryPolicy::Blend,
                    1 => RecoveryPolicy::Immediate,
                    _ => RecoveryPolicy::Hold,
                };
                self.cfg.recovery = policy;
                // holding for an approval that the new policy does not want: go on as it says
                if self.awaiting_approval && policy != RecoveryPolicy::Hold {
                    self.awaiting_approval = false;
                    self.begin_switch_back(t_us, policy == RecoveryPolicy::Immediate, out);
                }
                return Ok(());
            }
            Param::BlendSpeed => {
                self.nav.set_blend_mps(v as f64);
                return Ok(());
            }
            Param::DenyGnss => {
                tr.extend(self.deny_gnss(t_us, on));
                return Ok(());
            }
            _ => {}
        }
        // the trajectory: never changed under a flight in progress, and it must still fit
        if *self.flight.state() != FlightState::Idle {
            return Err("trajectory in progress: stop it first (31011 0)".into());
        }
        let mut f = self.flight.config().clone();
        let t = &mut f.params;
        match p {
            Param::TrajEnable => f.enabled = on,
            Param::TrajShape => {
                t.shape = if on {
                    Shape::Vertical
                } else {
                    Shape::Horizontal
                }
            }
            Param::TrajAmplitude => t.amplitude_m = v as f64,
            Param::TrajPeakToPeak => t.peak_to_peak_m = v as f64,
            Param::TrajSpeed => t.speed_mps = v as f64,
            Param::TrajHeading => t.heading_rad = (v as f64).to_radians(),
            Param::TrajHeadingFromVehicle => f.heading_from_vehicle = on,
            Param::TrajLeg => t.leg_m = v as f64,
            Param::TrajLegs => t.legs = v as u32,
            Param::TrajTurn => t.turn_s = v as f64,
            Param::TrajInDeadReckoning => f.allow_in_dead_reckoning = on,
            Param::Recovery | Param::BlendSpeed | Param::DenyGnss => unreachable!("handled above"),
        }
        Trajectory::plan(f.params, f.envelope, [0.0; 3])
            .map_err(|e| format!("does not fit: {e}"))?;
        self.flight.set_config(f);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_fit_mavlink_and_are_unique() {
        for (i, s) in PARAMS.iter().enumerate() {
            assert!(s.name.len() <= PARAM_NAME_MAX, "{}", s.name);
            assert!(s.name.is_ascii());
            assert_eq!(find(s.name).map(|(j, _)| j), Some(i));
            assert!(s.min < s.max);
        }
        assert_eq!(find("QPN_TRAJ_AMP_M\0\0").map(|(i, _)| i), Some(2));
        assert!(find("EK3_SRC1_POSXY").is_none());
    }

    #[test]
    fn checks_refuse_what_cannot_be_a_value() {
        let legs = &PARAMS[find("QPN_TRAJ_LEGS").unwrap().0];
        assert!(legs.check(4.0).is_ok());
        assert!(legs.check(2.5).is_err());
        assert!(legs.check(0.0).is_err());
        assert!(legs.check(f32::NAN).is_err());
        assert!(legs.check(f32::INFINITY).is_err());
    }
}
