//! Typed engine events for the journal: what happened, with its fields and the level to log it at.
//!
//! The engine never logs: it reports an [`Event`] in [`crate::types::Output::Event`]
//! and the shell logs it at [`Event::level`] ([`std::fmt::Display`] is the one-line text;
//! `serde` gives the typed fields for JSON). An event's level matches what the ground station
//! hears about the same thing: a STATUSTEXT sent as CRITICAL goes with an `Error` event.

use crate::flight::StopReason;
use crate::gnss::{GnssState, GnssTransition, LossReason};
use crate::rates::{msg_id, RateEvent};
use crate::switching::{SourceSet, SwitchEvent};
use crate::types::AutopilotKind;
use crate::vehicle::VehicleEvent;
use serde::Serialize;

/// How loud an event is in the journal (the shell maps it onto its logger's levels).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventLevel {
    /// Routine detail.
    Debug,
    /// Normal operation.
    Info,
    /// Degraded, or worth an operator's look.
    Warn,
    /// Something failed (the ground station hears it as CRITICAL).
    Error,
}

/// A MAVLink message id, shown and serialised by its name when the engine knows it
/// (`RAW_IMU`, not 27).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct MessageId(pub u32);

impl MessageId {
    /// The message name, for the messages the engine requests.
    pub fn name(self) -> Option<&'static str> {
        Some(match self.0 {
            msg_id::SYS_STATUS => "SYS_STATUS",
            msg_id::GPS_RAW_INT => "GPS_RAW_INT",
            msg_id::SCALED_IMU => "SCALED_IMU",
            msg_id::RAW_IMU => "RAW_IMU",
            msg_id::ATTITUDE => "ATTITUDE",
            msg_id::LOCAL_POSITION_NED => "LOCAL_POSITION_NED",
            msg_id::HIGHRES_IMU => "HIGHRES_IMU",
            msg_id::EKF_STATUS_REPORT => "EKF_STATUS_REPORT",
            msg_id::ESTIMATOR_STATUS => "ESTIMATOR_STATUS",
            _ => return None,
        })
    }
}

impl std::fmt::Display for MessageId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.name() {
            Some(n) => f.write_str(n),
            None => write!(f, "message {}", self.0),
        }
    }
}

impl std::fmt::Debug for MessageId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(self, f)
    }
}

impl Serialize for MessageId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.name() {
            Some(n) => s.serialize_str(n),
            None => s.serialize_u32(self.0),
        }
    }
}

/// Why dead reckoning was judged untrusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UntrustReason {
    /// σ stayed over the limit for a second.
    SigmaOverLimit,
    /// The network disagreed with the IMU window after window.
    ModelVsImu,
    /// The IMU clips (saturated samples): the network's inputs are outside anything real.
    ImuClipping,
    /// The dead-reckoned speed stayed beyond the plausible limit.
    ImplausibleSpeed,
}

/// Why a ground-station command was refused before it was acted on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandRefusal {
    /// The sender is not in `[mavlink] command_senders`.
    UnknownSender,
    /// A signing key is set and the command was not signed with it.
    Unsigned,
}

impl CommandRefusal {
    /// A word or two for a STATUSTEXT.
    pub fn short(self) -> &'static str {
        match self {
            CommandRefusal::UnknownSender => "unknown sender",
            CommandRefusal::Unsigned => "unsigned",
        }
    }
}

/// Why a frame was dropped before decoding, by its MAVLink 2 signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SignatureRefusal {
    /// Unsigned, and `[mavlink] require_signing` is set.
    Unsigned,
    /// Signed, but not with our key (or altered).
    BadSignature,
    /// Signed, but its timestamp is not after the last of its stream: a replay.
    Replayed,
    /// A new stream whose timestamp is over a minute behind ours.
    TooOld,
    /// A new stream when too many are known.
    TooManyStreams,
}

/// Something the shell should log.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// First vehicle heartbeat, or heartbeat regained after a loss.
    VehicleConnected {
        /// Its firmware family.
        autopilot: AutopilotKind,
    },
    /// No vehicle heartbeat for the timeout, or the link went down.
    VehicleLost,
    /// The autopilot's boot clock went backwards.
    VehicleRebooted,
    /// Flight mode (custom_mode) changed.
    VehicleModeChanged {
        /// Previous custom mode.
        from: u32,
        /// New custom mode.
        to: u32,
    },
    /// Armed state changed.
    VehicleArmed {
        /// Armed now.
        armed: bool,
    },
    /// A requested stream arrives.
    StreamConfirmed {
        /// The message.
        message: MessageId,
    },
    /// A stream request failed.
    StreamFailed {
        /// The message.
        message: MessageId,
        /// MAV_RESULT, when refused (None: no answer).
        result: Option<u8>,
    },
    /// The IMU request moved to the next message in the chain.
    ImuFallback {
        /// Given up.
        from: MessageId,
        /// Tried next.
        to: MessageId,
    },
    /// No IMU message could be had at all.
    NoImu,
    /// A stream was accepted but nothing arrived yet: asked again.
    StreamSilent {
        /// The message.
        message: MessageId,
    },
    /// The GNSS monitor changed state.
    GnssChanged {
        /// Previous state.
        from: GnssState,
        /// New state.
        to: GnssState,
        /// The reason, when the new state is Degraded or Lost.
        reason: Option<LossReason>,
    },
    /// The model failed on a window; the window was dropped.
    WindowDropped {
        /// The model's error.
        error: String,
    },
    /// Dead reckoning is no longer trusted.
    DeadReckoningUntrusted {
        /// Why.
        reason: UntrustReason,
        /// Horizontal 1σ, m.
        sigma_h_m: f64,
        /// Consecutive windows disagreeing with the IMU.
        disagreeing_windows: u32,
    },
    /// An EKF source-set switch was requested.
    SourceRequested {
        /// The set.
        set: SourceSet,
        /// Attempt number from 1.
        attempt: u8,
    },
    /// The autopilot refused the source-set switch.
    SourceRefused {
        /// The set.
        set: SourceSet,
        /// MAV_RESULT.
        result: u8,
    },
    /// Telemetry confirms the source set is in use.
    SourceConfirmed {
        /// The set.
        set: SourceSet,
    },
    /// No confirmation of the source set after all retries.
    SourceFailed {
        /// The set.
        set: SourceSet,
    },
    /// The periodic trajectory started (0 s: primed, waiting for OFFBOARD).
    TrajectoryStarted {
        /// Its duration, s.
        duration_s: f64,
    },
    /// The periodic trajectory was refused.
    TrajectoryRefused {
        /// Why, as the operator reads it.
        reason: String,
    },
    /// The periodic trajectory stopped.
    TrajectoryStopped {
        /// Why.
        reason: StopReason,
    },
    /// A command was refused for who sent it or how (answered MAV_RESULT_DENIED).
    CommandRefused {
        /// MAV_CMD number.
        command: u16,
        /// Sender system id.
        from_system: u8,
        /// Sender component id.
        from_component: u8,
        /// Why.
        reason: CommandRefusal,
    },
    /// The model does not fit the IMU stream (another IMU, or a slower rate): said once.
    ModelMisfit {
        /// How.
        misfit: crate::model_fit::Misfit,
    },
    /// While dead reckoning, a window unlike the model's training inputs (σ widened): said
    /// once per run.
    InputsOutOfRange {
        /// The worst excess of the window.
        excess: crate::ood::OutOfRange,
    },
    /// A ground station set one of our parameters.
    ParamSet {
        /// Parameter name.
        name: String,
        /// The value now in force.
        value: f32,
        /// Sender system id.
        from_system: u8,
        /// Sender component id.
        from_component: u8,
    },
    /// A parameter write was refused (answered with the unchanged value).
    ParamRefused {
        /// Parameter name.
        name: String,
        /// The value asked for.
        value: f32,
        /// Sender system id.
        from_system: u8,
        /// Sender component id.
        from_component: u8,
        /// Why.
        reason: String,
    },
    /// Frames dropped for their signature (the first of a burst; `dropped` counts since the
    /// last such event).
    FramesRefused {
        /// Sender system id of this frame.
        from_system: u8,
        /// Sender component id of this frame.
        from_component: u8,
        /// Its message.
        message: MessageId,
        /// Why.
        reason: SignatureRefusal,
        /// Frames dropped for their signature since the last event, this one included.
        dropped: u64,
    },
}

impl Event {
    /// The journal level (an `Error` is what the ground station hears as CRITICAL).
    pub fn level(&self) -> EventLevel {
        use EventLevel::*;
        match self {
            Event::VehicleConnected { .. }
            | Event::ParamSet { .. }
            | Event::VehicleModeChanged { .. }
            | Event::VehicleArmed { .. }
            | Event::StreamConfirmed { .. }
            | Event::StreamSilent { .. }
            | Event::SourceConfirmed { .. }
            | Event::TrajectoryStarted { .. } => Info,
            Event::SourceRequested { .. } => Debug,
            Event::VehicleLost
            | Event::VehicleRebooted
            | Event::StreamFailed { .. }
            | Event::ImuFallback { .. }
            | Event::WindowDropped { .. }
            | Event::TrajectoryRefused { .. }
            | Event::CommandRefused { .. }
            | Event::ParamRefused { .. }
            | Event::ModelMisfit { .. }
            | Event::InputsOutOfRange { .. }
            | Event::FramesRefused { .. } => Warn,
            Event::GnssChanged { to, .. } => match to {
                GnssState::Lost => Warn,
                _ => Info,
            },
            Event::TrajectoryStopped { reason } => match reason {
                StopReason::Finished | StopReason::Operator => Info,
                _ => Warn,
            },
            Event::NoImu
            | Event::DeadReckoningUntrusted { .. }
            | Event::SourceRefused { .. }
            | Event::SourceFailed { .. } => Error,
        }
    }

    /// The event's name (its `event` tag in JSON).
    pub fn name(&self) -> &'static str {
        match self {
            Event::VehicleConnected { .. } => "vehicle_connected",
            Event::VehicleLost => "vehicle_lost",
            Event::VehicleRebooted => "vehicle_rebooted",
            Event::VehicleModeChanged { .. } => "vehicle_mode_changed",
            Event::VehicleArmed { .. } => "vehicle_armed",
            Event::StreamConfirmed { .. } => "stream_confirmed",
            Event::StreamFailed { .. } => "stream_failed",
            Event::ImuFallback { .. } => "imu_fallback",
            Event::NoImu => "no_imu",
            Event::StreamSilent { .. } => "stream_silent",
            Event::GnssChanged { .. } => "gnss_changed",
            Event::WindowDropped { .. } => "window_dropped",
            Event::DeadReckoningUntrusted { .. } => "dead_reckoning_untrusted",
            Event::SourceRequested { .. } => "source_requested",
            Event::SourceRefused { .. } => "source_refused",
            Event::SourceConfirmed { .. } => "source_confirmed",
            Event::SourceFailed { .. } => "source_failed",
            Event::TrajectoryStarted { .. } => "trajectory_started",
            Event::TrajectoryRefused { .. } => "trajectory_refused",
            Event::TrajectoryStopped { .. } => "trajectory_stopped",
            Event::CommandRefused { .. } => "command_refused",
            Event::FramesRefused { .. } => "frames_refused",
            Event::ParamSet { .. } => "param_set",
            Event::ModelMisfit { .. } => "model_misfit",
            Event::InputsOutOfRange { .. } => "inputs_out_of_range",
            Event::ParamRefused { .. } => "param_refused",
        }
    }
}

impl std::fmt::Display for Event {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Event::VehicleConnected { autopilot } => write!(f, "vehicle connected: {autopilot:?}"),
            Event::VehicleLost => write!(f, "vehicle heartbeat lost"),
            Event::VehicleRebooted => write!(f, "vehicle rebooted (boot time went back)"),
            Event::VehicleModeChanged { from, to } => write!(f, "vehicle mode {from} -> {to}"),
            Event::VehicleArmed { armed } => {
                write!(f, "vehicle {}", if *armed { "armed" } else { "disarmed" })
            }
            Event::StreamConfirmed { message } => write!(f, "rates: {message} streaming"),
            Event::StreamFailed {
                message,
                result: Some(r),
            } => write!(f, "rates: {message} refused (MAV_RESULT {r})"),
            Event::StreamFailed {
                message,
                result: None,
            } => write!(f, "rates: {message} request failed (no answer)"),
            Event::ImuFallback { from, to } => {
                write!(f, "rates: no {from}, falling back to {to}")
            }
            Event::NoImu => write!(f, "rates: the autopilot sends no IMU message"),
            Event::StreamSilent { message } => {
                write!(f, "rates: {message} accepted but silent, asked again")
            }
            Event::GnssChanged { from, to, reason } => match reason {
                Some(r) => write!(f, "gnss: {from:?} -> {to:?} ({r:?})"),
                None => write!(f, "gnss: {from:?} -> {to:?}"),
            },
            Event::WindowDropped { error } => write!(f, "model: window dropped: {error}"),
            Event::DeadReckoningUntrusted {
                reason,
                sigma_h_m,
                disagreeing_windows,
            } => {
                let why = match reason {
                    UntrustReason::SigmaOverLimit => "sigma over the limit",
                    UntrustReason::ModelVsImu => "model vs IMU",
                    UntrustReason::ImuClipping => "IMU clipping",
                    UntrustReason::ImplausibleSpeed => "implausible speed",
                };
                write!(
                    f,
                    "dead reckoning untrusted: {why} (σ {sigma_h_m:.1} m, \
                     {disagreeing_windows} disagreeing windows)"
                )
            }
            Event::SourceRequested { set, attempt } => {
                write!(
                    f,
                    "switch: EKF source set {} requested ({set:?}, attempt {attempt})",
                    *set as u8
                )
            }
            Event::SourceRefused { set, result } => write!(
                f,
                "switch: EKF source set {} ({set:?}) refused (MAV_RESULT {result})",
                *set as u8
            ),
            Event::SourceConfirmed { set } => {
                write!(f, "switch: EKF on source set {} ({set:?})", *set as u8)
            }
            Event::SourceFailed { set } => write!(
                f,
                "switch: EKF not on source set {} ({set:?}) after all retries",
                *set as u8
            ),
            Event::TrajectoryStarted { duration_s } => {
                write!(f, "trajectory: started ({duration_s:.0} s)")
            }
            Event::TrajectoryRefused { reason } => write!(f, "trajectory: refused: {reason}"),
            Event::TrajectoryStopped { reason } => write!(f, "trajectory: stopped: {reason:?}"),
            Event::CommandRefused {
                command,
                from_system,
                from_component,
                reason,
            } => {
                let why = match reason {
                    CommandRefusal::UnknownSender => "sender not in [mavlink] command_senders",
                    CommandRefusal::Unsigned => "not signed with our key",
                };
                write!(
                    f,
                    "command {command} from {from_system}/{from_component} refused: {why}"
                )
            }
            Event::FramesRefused {
                from_system,
                from_component,
                message,
                reason,
                dropped,
            } => {
                let why = match reason {
                    SignatureRefusal::Unsigned => "unsigned (require_signing)",
                    SignatureRefusal::BadSignature => "bad signature",
                    SignatureRefusal::Replayed => {
                        "replayed (timestamp not after its stream's last)"
                    }
                    SignatureRefusal::TooOld => "signature timestamp over a minute old",
                    SignatureRefusal::TooManyStreams => "too many signed streams",
                };
                write!(
                    f,
                    "signing: {message} from {from_system}/{from_component} dropped: {why} \
                     ({dropped} dropped since the last report)"
                )
            }
            Event::ModelMisfit { misfit } => write!(f, "model: {misfit}"),
            Event::InputsOutOfRange { excess } => write!(
                f,
                "IMU unlike the model's training data: {excess}; σ widened"
            ),
            Event::ParamSet {
                name,
                value,
                from_system,
                from_component,
            } => write!(
                f,
                "parameter {name} = {value} (set by {from_system}/{from_component})"
            ),
            Event::ParamRefused {
                name,
                value,
                from_system,
                from_component,
                reason,
            } => write!(
                f,
                "parameter {name} = {value} from {from_system}/{from_component} refused: {reason}"
            ),
        }
    }
}

impl From<VehicleEvent> for Event {
    fn from(ev: VehicleEvent) -> Self {
        match ev {
            VehicleEvent::Connected(autopilot) => Event::VehicleConnected { autopilot },
            VehicleEvent::Lost => Event::VehicleLost,
            VehicleEvent::Rebooted => Event::VehicleRebooted,
            VehicleEvent::ModeChanged { from, to } => Event::VehicleModeChanged { from, to },
            VehicleEvent::ArmedChanged(armed) => Event::VehicleArmed { armed },
        }
    }
}

impl From<&RateEvent> for Event {
    fn from(ev: &RateEvent) -> Self {
        match *ev {
            RateEvent::Streaming(id) => Event::StreamConfirmed {
                message: MessageId(id),
            },
            RateEvent::Failed(id, result) => Event::StreamFailed {
                message: MessageId(id),
                result,
            },
            RateEvent::ImuFallback { from, to } => Event::ImuFallback {
                from: MessageId(from),
                to: MessageId(to),
            },
            RateEvent::NoImu => Event::NoImu,
            RateEvent::StillSilent(id) => Event::StreamSilent {
                message: MessageId(id),
            },
        }
    }
}

impl From<SwitchEvent> for Event {
    fn from(ev: SwitchEvent) -> Self {
        match ev {
            SwitchEvent::Sent(set, attempt) => Event::SourceRequested { set, attempt },
            SwitchEvent::Refused(set, result) => Event::SourceRefused { set, result },
            SwitchEvent::Confirmed(set) => Event::SourceConfirmed { set },
            SwitchEvent::Failed(set) => Event::SourceFailed { set },
        }
    }
}

impl From<&GnssTransition> for Event {
    fn from(tr: &GnssTransition) -> Self {
        Event::GnssChanged {
            from: tr.from,
            to: tr.to,
            reason: tr.reason,
        }
    }
}

#[cfg(test)]
mod tests;
