//! Asks the autopilot for the streams the daemon needs and checks that they really arrive.
//!
//! One MAV_CMD_SET_MESSAGE_INTERVAL (511) is outstanding at a time, because COMMAND_ACK names
//! only the command, not the message. Each request is retried on ACK timeout with
//! `confirmation` stepped, and the IMU request falls back along a per-autopilot chain when
//! refused, unanswered, or accepted but never streamed (ArduPilot does not stream HIGHRES_IMU
//! on most boards; PX4 prefers it). The whole plan starts again after a reconnect or reboot.
//! The achieved rate of every stream is measured from the inputs themselves.

use crate::types::{AutopilotKind, CommandOut, ImuSource, Input};
use std::collections::BTreeMap;

/// MAV_CMD_SET_MESSAGE_INTERVAL.
pub const CMD_SET_MESSAGE_INTERVAL: u16 = 511;
/// MAVLink message ids we request.
pub mod msg_id {
    /// SYS_STATUS.
    pub const SYS_STATUS: u32 = 1;
    /// GPS_RAW_INT.
    pub const GPS_RAW_INT: u32 = 24;
    /// SCALED_IMU.
    pub const SCALED_IMU: u32 = 26;
    /// RAW_IMU.
    pub const RAW_IMU: u32 = 27;
    /// ATTITUDE.
    pub const ATTITUDE: u32 = 30;
    /// LOCAL_POSITION_NED.
    pub const LOCAL_POSITION_NED: u32 = 32;
    /// HIGHRES_IMU.
    pub const HIGHRES_IMU: u32 = 105;
    /// EKF_STATUS_REPORT (ArduPilot).
    pub const EKF_STATUS_REPORT: u32 = 193;
    /// ESTIMATOR_STATUS (PX4).
    pub const ESTIMATOR_STATUS: u32 = 230;
}

/// The rates wanted, Hz (from `[rates]`), and the retry policy.
#[derive(Debug, Clone, PartialEq)]
pub struct RatePlan {
    /// IMU stream, Hz.
    pub imu_hz: f64,
    /// ATTITUDE, Hz.
    pub attitude_hz: f64,
    /// LOCAL_POSITION_NED, Hz.
    pub local_position_hz: f64,
    /// GPS_RAW_INT, Hz.
    pub gps_hz: f64,
    /// EKF_STATUS_REPORT / ESTIMATOR_STATUS, Hz.
    pub estimator_status_hz: f64,
    /// SYS_STATUS, Hz.
    pub sys_status_hz: f64,
    /// ACK timeout, µs.
    pub ack_timeout_us: u64,
    /// Retries per request.
    pub retries: u8,
    /// Accepted but nothing arrived for this long ⇒ treat as refused, µs.
    pub verify_timeout_us: u64,
}

impl Default for RatePlan {
    fn default() -> Self {
        Self {
            imu_hz: 200.0,
            attitude_hz: 50.0,
            local_position_hz: 30.0,
            gps_hz: 5.0,
            estimator_status_hz: 5.0,
            sys_status_hz: 2.0,
            ack_timeout_us: 1_000_000,
            retries: 3,
            verify_timeout_us: 3_000_000,
        }
    }
}

/// Where one request stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestState {
    /// Not sent yet.
    Queued,
    /// Sent, waiting for COMMAND_ACK.
    AwaitingAck {
        /// When it was sent, µs.
        sent_us: u64,
        /// Sends so far (1 = first).
        attempts: u8,
    },
    /// Accepted; waiting for the first message of the stream.
    Verifying {
        /// When the ACK came, µs.
        since_us: u64,
    },
    /// Streaming as requested.
    Streaming,
    /// Refused (MAV_RESULT number), unanswered (None) or accepted but silent.
    Failed(Option<u8>),
}

/// One message stream the plan asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Message id.
    pub message_id: u32,
    /// Rate wanted, Hz.
    pub rate_hz: f64,
    /// Progress.
    pub state: RequestState,
    /// True for the IMU request (which has fallbacks).
    pub is_imu: bool,
    /// Accepted-but-silent timeouts so far (a non-IMU stream is asked for again each time).
    pub silent_timeouts: u32,
}

/// Something the requester wants reported.
#[derive(Debug, Clone, PartialEq)]
pub enum RateEvent {
    /// A stream is confirmed.
    Streaming(u32),
    /// A request failed (message id, MAV_RESULT if refused).
    Failed(u32, Option<u8>),
    /// The IMU request moved to the next message in the chain.
    ImuFallback {
        /// Message id given up.
        from: u32,
        /// Message id tried next.
        to: u32,
    },
    /// No IMU message could be had at all.
    NoImu,
    /// Accepted but nothing arrived yet: asked again (ArduPilot sends LOCAL_POSITION_NED only
    /// once its EKF has an origin, so this is normal before the first GNSS fix). Reported once.
    StillSilent(u32),
}

/// The IMU message preference per autopilot.
pub fn imu_chain(ap: AutopilotKind) -> &'static [u32] {
    match ap {
        AutopilotKind::ArduPilot => &[msg_id::RAW_IMU, msg_id::SCALED_IMU, msg_id::HIGHRES_IMU],
        AutopilotKind::Px4 => &[msg_id::HIGHRES_IMU, msg_id::SCALED_IMU, msg_id::RAW_IMU],
        AutopilotKind::Other(_) => &[msg_id::HIGHRES_IMU, msg_id::RAW_IMU, msg_id::SCALED_IMU],
    }
}

/// Message id an input came from, for the rate meter and stream verification.
pub fn input_message_id(input: &Input) -> Option<u32> {
    Some(match input {
        Input::Imu(s) => match s.source {
            ImuSource::RawImu => msg_id::RAW_IMU,
            ImuSource::ScaledImu(1) => msg_id::SCALED_IMU,
            ImuSource::ScaledImu(2) => 116,
            ImuSource::ScaledImu(_) => 129,
            ImuSource::HighresImu => msg_id::HIGHRES_IMU,
        },
        Input::Gnss(_) => msg_id::GPS_RAW_INT,
        Input::Attitude(_) => msg_id::ATTITUDE,
        Input::LocalPosition(_) => msg_id::LOCAL_POSITION_NED,
        Input::EkfStatus(_) => msg_id::EKF_STATUS_REPORT,
        Input::EstimatorStatus(_) => msg_id::ESTIMATOR_STATUS,
        Input::SysStatus(_) => msg_id::SYS_STATUS,
        Input::Heartbeat(_) => 0,
        _ => return None,
    })
}

/// Counts arrivals per message id over a sliding window to report achieved rates.
#[derive(Debug, Clone, Default)]
pub struct RateMeter {
    window_start_us: Option<u64>,
    counts: BTreeMap<u32, u32>,
    last_rates_hz: BTreeMap<u32, f64>,
}

/// The measuring window of [`RateMeter`], µs.
pub const RATE_WINDOW_US: u64 = 2_000_000;

/// A request that fails while its message already arrives at this share of the asked rate
/// counts as streaming.
pub const ALREADY_STREAMING_SHARE: f64 = 0.8;

impl RateMeter {
    /// Count one arrival of `message_id` at `t_us`.
    pub fn count(&mut self, t_us: u64, message_id: u32) {
        self.roll(t_us);
        *self.counts.entry(message_id).or_insert(0) += 1;
    }

    /// Close the window if it is over.
    pub fn roll(&mut self, t_us: u64) {
        let start = *self.window_start_us.get_or_insert(t_us);
        let span = t_us.saturating_sub(start);
        if span >= RATE_WINDOW_US {
            let secs = span as f64 / 1e6;
            self.last_rates_hz = self
                .counts
                .iter()
                .map(|(&id, &n)| (id, n as f64 / secs))
                .collect();
            self.counts.clear();
            self.window_start_us = Some(t_us);
        }
    }

    /// Achieved rates over the last complete window, Hz by message id.
    pub fn rates_hz(&self) -> &BTreeMap<u32, f64> {
        &self.last_rates_hz
    }
}

/// The request state machine.
#[derive(Debug, Clone)]
pub struct RateRequester {
    plan: RatePlan,
    autopilot: Option<AutopilotKind>,
    requests: Vec<Request>,
    imu_chain_pos: usize,
    meter: RateMeter,
}

impl RateRequester {
    /// A requester that does nothing until [`RateRequester::start`].
    pub fn new(plan: RatePlan) -> Self {
        Self {
            plan,
            autopilot: None,
            requests: Vec::new(),
            imu_chain_pos: 0,
            meter: RateMeter::default(),
        }
    }

    /// (Re)start the whole plan for `ap` (after connect, reconnect or reboot).
    pub fn start(&mut self, ap: AutopilotKind) {
        self.autopilot = Some(ap);
        self.imu_chain_pos = 0;
        let est = match ap {
            AutopilotKind::Px4 => msg_id::ESTIMATOR_STATUS,
            _ => msg_id::EKF_STATUS_REPORT,
        };
        let p = &self.plan;
        let mut reqs = vec![Request {
            message_id: imu_chain(ap)[0],
            rate_hz: p.imu_hz,
            state: RequestState::Queued,
            is_imu: true,
            silent_timeouts: 0,
        }];
        for (id, hz) in [
            (msg_id::ATTITUDE, p.attitude_hz),
            (msg_id::LOCAL_POSITION_NED, p.local_position_hz),
            (msg_id::GPS_RAW_INT, p.gps_hz),
            (est, p.estimator_status_hz),
            (msg_id::SYS_STATUS, p.sys_status_hz),
        ] {
            reqs.push(Request {
                message_id: id,
                rate_hz: hz,
                state: RequestState::Queued,
                is_imu: false,
                silent_timeouts: 0,
            });
        }
        self.requests = reqs;
    }

    /// The requests and where they stand.
    pub fn requests(&self) -> &[Request] {
        &self.requests
    }

    /// Achieved rates, Hz by message id.
    pub fn achieved_hz(&self) -> &BTreeMap<u32, f64> {
        self.meter.rates_hz()
    }

    /// Feed an input at `t_us`; push commands to send and events to report.
    pub fn step(
        &mut self,
        t_us: u64,
        input: &Input,
        cmds: &mut Vec<CommandOut>,
        events: &mut Vec<RateEvent>,
    ) {
        if let Some(id) = input_message_id(input) {
            self.meter.count(t_us, id);
            for r in self.requests.iter_mut() {
                if r.message_id == id && matches!(r.state, RequestState::Verifying { .. }) {
                    r.state = RequestState::Streaming;
                    events.push(RateEvent::Streaming(id));
                }
            }
        } else {
            self.meter.roll(t_us);
        }
        if let Input::CommandAck(ack) = input {
            if ack.command == CMD_SET_MESSAGE_INTERVAL {
                self.on_ack(t_us, ack.result, events);
            }
        }
        self.on_time(t_us, events);
        self.send_next(t_us, cmds);
    }

    fn on_ack(&mut self, t_us: u64, result: u8, events: &mut Vec<RateEvent>) {
        let Some(i) = self
            .requests
            .iter()
            .position(|r| matches!(r.state, RequestState::AwaitingAck { .. }))
        else {
            return; // a stray or duplicate ACK
        };
        match result {
            0 => self.requests[i].state = RequestState::Verifying { since_us: t_us },
            // MAV_RESULT_IN_PROGRESS: keep waiting
            5 => {}
            // TEMPORARILY_REJECTED: retry later, counted as an attempt
            1 => {
                if let RequestState::AwaitingAck { attempts, .. } = self.requests[i].state {
                    self.requests[i].state = RequestState::AwaitingAck {
                        sent_us: t_us,
                        attempts,
                    };
                }
            }
            r => self.fail(i, Some(r), events),
        }
    }

    fn on_time(&mut self, t_us: u64, events: &mut Vec<RateEvent>) {
        for i in 0..self.requests.len() {
            match self.requests[i].state {
                RequestState::AwaitingAck { sent_us, attempts }
                    if t_us.saturating_sub(sent_us) >= self.plan.ack_timeout_us =>
                {
                    if attempts > self.plan.retries {
                        self.fail(i, None, events);
                    } else {
                        // resend: mark queued with the attempt count kept by send_next
                        self.requests[i].state = RequestState::AwaitingAck {
                            sent_us: u64::MAX,
                            attempts,
                        };
                    }
                }
                RequestState::Verifying { since_us }
                    if t_us.saturating_sub(since_us) >= self.plan.verify_timeout_us =>
                {
                    if self.requests[i].is_imu {
                        self.fail(i, Some(0), events);
                    } else {
                        // keep asking: the stream may depend on the autopilot's state
                        let r = &mut self.requests[i];
                        if r.silent_timeouts == 0 {
                            events.push(RateEvent::StillSilent(r.message_id));
                        }
                        r.silent_timeouts = r.silent_timeouts.saturating_add(1);
                        r.state = RequestState::Queued;
                    }
                }
                _ => {}
            }
        }
    }

    fn fail(&mut self, i: usize, result: Option<u8>, events: &mut Vec<RateEvent>) {
        let id = self.requests[i].message_id;
        // unanswered or refused, but already arriving at the rate asked (set by the
        // autopilot's own stream parameters, or a log replayed without our ACKs): that is
        // what the request was for, so it stands; falling back would drop a good stream
        let wanted_hz = self.requests[i].rate_hz * ALREADY_STREAMING_SHARE;
        let rates = self.meter.rates_hz();
        let arriving = |m: u32| rates.get(&m).is_some_and(|&hz| hz >= wanted_hz);
        if arriving(id) {
            self.requests[i].state = RequestState::Streaming;
            events.push(RateEvent::Streaming(id));
            return;
        }
        let chain = imu_chain(self.autopilot.unwrap_or(AutopilotKind::Other(0)));
        if self.requests[i].is_imu {
            // another IMU message of the chain already arrives at the rate: take that one
            if let Some(&to) = chain.iter().find(|&&m| m != id && arriving(m)) {
                events.push(RateEvent::Failed(id, result));
                events.push(RateEvent::ImuFallback { from: id, to });
                if let Some(pos) = chain.iter().position(|&m| m == to) {
                    self.imu_chain_pos = pos;
                }
                self.requests[i].message_id = to;
                self.requests[i].state = RequestState::Streaming;
                events.push(RateEvent::Streaming(to));
                return;
            }
        }
        events.push(RateEvent::Failed(id, result));
        if self.requests[i].is_imu {
            if self.imu_chain_pos + 1 < chain.len() {
                self.imu_chain_pos += 1;
                let to = chain[self.imu_chain_pos];
                events.push(RateEvent::ImuFallback { from: id, to });
                self.requests[i].message_id = to;
                self.requests[i].state = RequestState::Queued;
                return;
            }
            events.push(RateEvent::NoImu);
        }
        self.requests[i].state = RequestState::Failed(result);
    }

    fn send_next(&mut self, t_us: u64, cmds: &mut Vec<CommandOut>) {
        // a resend is due?
        for r in self.requests.iter_mut() {
            if let RequestState::AwaitingAck { sent_us, attempts } = r.state {
                if sent_us == u64::MAX {
                    r.state = RequestState::AwaitingAck {
                        sent_us: t_us,
                        attempts: attempts + 1,
                    };
                    cmds.push(command(r, attempts));
                }
                return; // one outstanding at a time
            }
        }
        if let Some(r) = self
            .requests
            .iter_mut()
            .find(|r| r.state == RequestState::Queued)
        {
            r.state = RequestState::AwaitingAck {
                sent_us: t_us,
                attempts: 1,
            };
            cmds.push(command(r, 0));
        }
    }
}

fn command(r: &Request, confirmation: u8) -> CommandOut {
    let interval_us = (1e6 / r.rate_hz).round() as f32;
    CommandOut {
        command: CMD_SET_MESSAGE_INTERVAL,
        params: [r.message_id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
        confirmation,
    }
}

#[cfg(test)]
mod tests;
