//! The journal side of engine outputs: events at their level with typed fields, STATUSTEXTs at their severity.
//!
//! The engine never logs ([`crate::engine::event`]); live mode hands each output here. Every
//! event line carries `event = <name>` and the event's own fields as typed tracing fields
//! (numbers stay numbers with `--log-format json`), under the `quadposnet::engine` target;
//! what the ground station hears goes to the journal under `quadposnet::statustext` at the
//! level of its severity (CRITICAL and worse are `error`).

use crate::engine::event::{Event, EventLevel};
use crate::engine::types::{Output, Severity};

/// Log at a level chosen at run time (tracing's macros want it fixed).
/// Engine events go to the `quadposnet::engine` target unless another is named.
macro_rules! at_level {
    (target: $target:expr, $level:expr, $($arg:tt)+) => {
        match $level {
            EventLevel::Debug => tracing::debug!(target: $target, $($arg)+),
            EventLevel::Info => tracing::info!(target: $target, $($arg)+),
            EventLevel::Warn => tracing::warn!(target: $target, $($arg)+),
            EventLevel::Error => tracing::error!(target: $target, $($arg)+),
        }
    };
    ($level:expr, $($arg:tt)+) => {
        at_level!(target: "quadposnet::engine", $level, $($arg)+)
    };
}

/// The journal level of a STATUSTEXT severity.
pub fn severity_level(severity: Severity) -> EventLevel {
    match severity {
        Severity::Emergency | Severity::Alert | Severity::Critical | Severity::Error => {
            EventLevel::Error
        }
        Severity::Warning => EventLevel::Warn,
        Severity::Notice | Severity::Info => EventLevel::Info,
        Severity::Debug => EventLevel::Debug,
    }
}

/// Log what the journal should hold of `output`: events and STATUSTEXTs (nothing else).
pub fn log_output(output: &Output) {
    match output {
        Output::Event(ev) => log_event(ev),
        Output::StatusText { severity, text } => {
            let severity_name = format!("{severity:?}").to_uppercase();
            at_level!(
                target: "quadposnet::statustext",
                severity_level(*severity),
                severity = %severity_name,
                "{text}"
            )
        }
        _ => {}
    }
}

/// Log one engine event at its level, its fields typed.
pub fn log_event(ev: &Event) {
    let (level, event) = (ev.level(), ev.name());
    match ev {
        Event::VehicleConnected { autopilot } => {
            at_level!(level, event, autopilot = ?autopilot, "{ev}")
        }
        Event::VehicleLost | Event::VehicleRebooted | Event::NoImu => {
            at_level!(level, event, "{ev}")
        }
        Event::VehicleModeChanged { from, to } => at_level!(level, event, from, to, "{ev}"),
        Event::VehicleArmed { armed } => at_level!(level, event, armed, "{ev}"),
        Event::StreamConfirmed { message } | Event::StreamSilent { message } => {
            at_level!(level, event, stream = %message, "{ev}")
        }
        Event::StreamFailed { message, result } => {
            at_level!(level, event, stream = %message, result = ?result, "{ev}")
        }
        Event::ImuFallback { from, to } => {
            at_level!(level, event, from = %from, to = %to, "{ev}")
        }
        Event::GnssChanged { from, to, reason } => {
            at_level!(level, event, from = ?from, to = ?to, reason = ?reason, "{ev}")
        }
        Event::WindowDropped { error } => at_level!(level, event, error = %error, "{ev}"),
        Event::DeadReckoningUntrusted {
            reason,
            sigma_h_m,
            disagreeing_windows,
        } => at_level!(
            level,
            event,
            reason = ?reason,
            sigma_h_m,
            disagreeing_windows,
            "{ev}"
        ),
        Event::SourceRequested { set, attempt } => {
            at_level!(level, event, set = ?set, attempt, "{ev}")
        }
        Event::SourceRefused { set, result } => {
            at_level!(level, event, set = ?set, result, "{ev}")
        }
        Event::SourceConfirmed { set } | Event::SourceFailed { set } => {
            at_level!(level, event, set = ?set, "{ev}")
        }
        Event::TrajectoryStarted { duration_s } => at_level!(level, event, duration_s, "{ev}"),
        Event::TrajectoryRefused { reason } => at_level!(level, event, reason = %reason, "{ev}"),
        Event::TrajectoryStopped { reason } => at_level!(level, event, reason = ?reason, "{ev}"),
        Event::CommandRefused {
            command,
            from_system,
            from_component,
            reason,
        } => at_level!(
            level,
            event,
            command,
            from_system,
            from_component,
            reason = ?reason,
            "{ev}"
        ),
        Event::FramesRefused {
            from_system,
            from_component,
            message,
            reason,
            dropped,
        } => at_level!(
            level,
            event,
            from_system,
            from_component,
            message = %message,
            reason = ?reason,
            dropped,
            "{ev}"
        ),
        Event::ModelMisfit { misfit } => at_level!(level, event, misfit = %misfit, "{ev}"),
        Event::InputsOutOfRange { excess } => at_level!(
            level,
            event,
            channel = excess.channel,
            value = excess.value,
            limit = excess.limit,
            "{ev}"
        ),
        Event::ParamSet {
            name,
            value,
            from_system,
            from_component,
        } => log_param(ev, name, *value, (*from_system, *from_component), None),
        Event::ParamRefused {
            name,
            value,
            from_system,
            from_component,
            reason,
        } => log_param(
            ev,
            name,
            *value,
            (*from_system, *from_component),
            Some(reason),
        ),
    }
}

/// A parameter write, taken or (with its reason) refused.
fn log_param(ev: &Event, name: &str, value: f32, from: (u8, u8), reason: Option<&String>) {
    let (level, event) = (ev.level(), ev.name());
    let (from_system, from_component) = from;
    at_level!(
        level,
        event,
        param = %name,
        value,
        from_system,
        from_component,
        reason = reason.map(tracing::field::display),
        "{ev}"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::gnss::{GnssState, LossReason};
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Buf(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Buf {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// The JSON lines logged while `f` runs.
    fn json_lines(f: impl FnOnce()) -> Vec<serde_json::Value> {
        let buf = Buf::default();
        let writer = buf.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_max_level(tracing::Level::DEBUG)
            .json()
            .with_writer(move || writer.clone())
            .finish();
        tracing::subscriber::with_default(subscriber, f);
        let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        text.lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    #[test]
    fn events_are_logged_at_their_level_with_typed_fields() {
        let lines = json_lines(|| {
            log_output(&Output::Event(Event::DeadReckoningUntrusted {
                reason: crate::engine::event::UntrustReason::SigmaOverLimit,
                sigma_h_m: 16.5,
                disagreeing_windows: 2,
            }));
            log_output(&Output::Event(Event::GnssChanged {
                from: GnssState::Healthy,
                to: GnssState::Lost,
                reason: Some(LossReason::NoFix),
            }));
            log_output(&Output::StatusText {
                severity: Severity::Critical,
                text: "QPN: autopilot sends no IMU".into(),
            });
            log_output(&Output::StatusText {
                severity: Severity::Debug,
                text: "detail".into(),
            });
            log_output(&Output::Heartbeat(
                crate::engine::types::DaemonState::Standby,
            ));
        });
        assert_eq!(lines.len(), 4, "{lines:?}");
        assert_eq!(lines[0]["level"], "ERROR");
        assert_eq!(lines[0]["fields"]["event"], "dead_reckoning_untrusted");
        assert_eq!(lines[0]["fields"]["sigma_h_m"], 16.5);
        assert_eq!(lines[0]["fields"]["disagreeing_windows"], 2);
        assert_eq!(lines[0]["target"], "quadposnet::engine");
        assert_eq!(lines[1]["level"], "WARN");
        assert_eq!(lines[1]["fields"]["to"], "Lost");
        assert_eq!(lines[2]["level"], "ERROR");
        assert_eq!(lines[2]["target"], "quadposnet::statustext");
        assert_eq!(lines[2]["fields"]["severity"], "CRITICAL");
        assert_eq!(lines[3]["level"], "DEBUG");
    }
}
