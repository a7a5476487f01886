//! The one feeder: frames, link events and the passing of time in; engine steps and their outputs out.
//!
//! Live mode ([`crate::app::live`]), replay ([`crate::app::replay`]) and the simulator's
//! lock-step ([`crate::sim::lockstep`]) hand everything they receive to a [`Feeder`], and the
//! scorer ([`crate::app::score`]) classifies frames with the same [`classify`]. So there is one
//! decode-and-classify, one addressing (from `[mavlink]`, see [`FeedConfig::from_config`]), one
//! tick rule and one set of counters. The feeder is sans-IO: no async runtime, sockets, files
//! or clocks. Every call carries its time: the live shell passes its receive stamps and its
//! clock, replay the tlog record times, the lock-step the simulated time.
//!
//! The tick rule: a [`Input::Tick`] is due one tick period ([`TICK_PERIOD_US`]) after the last
//! input handed to the engine (ticks included) and is stamped with that deadline. It is issued
//! by the first call that shows time has passed the deadline: a frame stamped after it (any
//! frame: from other systems, undecodable, of unknown id) or [`Feeder::idle`] with a later
//! `now_us`. A frame stamped exactly at the deadline wins over the tick. At most
//! [`MAX_TICK_FILL_US`] of silence is filled in one call (a time jump in a file, a suspended
//! process); beyond it ticks resume from that call's time. Before the first input no ticks are
//! due unless [`Feeder::start`] set a start time (live mode: our HEARTBEAT goes out before the
//! vehicle is heard).

use crate::config::Config;
use crate::engine::event::{Event, MessageId, SignatureRefusal};
use crate::engine::types::{Input, LinkEvent, Output};
use crate::engine::Engine;
use crate::mav::decode::{decode, decode_ack, raw_command_ack, Addressing, Ignored};
use crate::mav::frame::RawFrame;
use crate::mav::signing::{Signing, Verdict};
use mavlink::dialects::ardupilotmega::MavMessage;

/// Tick period, µs: a Tick after this long without any input (10 Hz).
pub const TICK_PERIOD_US: u64 = 100_000;
/// Longest silence filled with ticks in one call, µs; beyond it ticks resume from that call.
pub const MAX_TICK_FILL_US: u64 = 60_000_000;
/// At most one [`Event::FramesRefused`] per this period, µs (the rest are counted in it).
pub const SIGNATURE_REPORT_PERIOD_US: u64 = 5_000_000;

/// How the feeder addresses and ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FeedConfig {
    /// Who we are and whom we listen to.
    pub ids: Addressing,
    /// Tick period, µs (> 0; [`TICK_PERIOD_US`] unless a test asks otherwise).
    pub tick_period_us: u64,
}

impl FeedConfig {
    /// The addressing of `[mavlink]` and the standard tick period.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            ids: addressing(cfg),
            tick_period_us: TICK_PERIOD_US,
        }
    }
}

/// Our identity and the vehicle's system id, from `[mavlink]`.
pub fn addressing(cfg: &Config) -> Addressing {
    Addressing {
        vehicle_system_id: cfg.mavlink.vehicle_system_id,
        vehicle_component_id: cfg.mavlink.vehicle_component_id,
        our_system_id: cfg.mavlink.system_id,
        our_component_id: cfg.mavlink.component_id,
    }
}

/// A frame decoded and classified: the message, and the engine input it is (or why not).
#[derive(Debug, Clone, PartialEq)]
pub struct Classified {
    /// The dialect message.
    pub msg: MavMessage,
    /// The engine input, or why the message is not one.
    pub input: Result<Input, Ignored>,
}

/// Decode `frame` and classify it for `ids`; `None` when its payload would not parse.
pub fn classify(ids: &Addressing, frame: &RawFrame) -> Option<Classified> {
    let msg = frame.decode().ok()?;
    let input = decode(ids, frame.system_id, frame.component_id, &msg);
    Some(Classified { msg, input })
}

/// What became of one frame handed to [`Feeder::on_frame`].
#[derive(Debug, Clone, PartialEq)]
pub enum Fed {
    /// It was this input, stepped into the engine.
    Input(Input),
    /// It decoded but is not an input (counted).
    Ignored(Ignored),
    /// Its payload would not parse (counted).
    Undecodable,
    /// Dropped for its signature before decoding (counted).
    Refused(SignatureRefusal),
}

/// Input kinds, in the order of [`FeedCounters::inputs`] (the `Input` variant names).
pub const INPUT_KINDS: [&str; 17] = [
    "Imu",
    "Gnss",
    "Attitude",
    "LocalPosition",
    "EkfStatus",
    "EstimatorStatus",
    "Heartbeat",
    "CommandAck",
    "Command",
    "SysStatus",
    "MessageInterval",
    "Timesync",
    "SimTruth",
    "Link",
    "RcOverride",
    "Tick",
    "Param",
];

/// Output kinds, in the order of [`FeedCounters::outputs`] (the `Output` variant names).
pub const OUTPUT_KINDS: [&str; 10] = [
    "Heartbeat",
    "Command",
    "Vision",
    "Setpoint",
    "StatusText",
    "NamedValue",
    "Timesync",
    "Ack",
    "Event",
    "ParamValue",
];

/// The index of an input's kind in [`INPUT_KINDS`].
pub fn input_kind(input: &Input) -> usize {
    match input {
        Input::Imu(_) => 0,
        Input::Gnss(_) => 1,
        Input::Attitude(_) => 2,
        Input::LocalPosition(_) => 3,
        Input::EkfStatus(_) => 4,
        Input::EstimatorStatus(_) => 5,
        Input::Heartbeat(_) => 6,
        Input::CommandAck(_) => 7,
        Input::Command(_) => 8,
        Input::SysStatus(_) => 9,
        Input::MessageInterval(_) => 10,
        Input::Timesync(_) => 11,
        Input::SimTruth(_) => 12,
        Input::Link(_) => 13,
        Input::RcOverride => 14,
        Input::Tick => 15,
        Input::Param(_) => 16,
    }
}

/// The index of an output's kind in [`OUTPUT_KINDS`].
pub fn output_kind(output: &Output) -> usize {
    match output {
        Output::Heartbeat(_) => 0,
        Output::Command(_) => 1,
        Output::Vision(_) => 2,
        Output::Setpoint(_) => 3,
        Output::StatusText { .. } => 4,
        Output::NamedValue { .. } => 5,
        Output::Timesync(_) => 6,
        Output::Ack { .. } => 7,
        Output::Event(_) => 8,
        Output::ParamValue { .. } => 9,
    }
}

/// What the feeder did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FeedCounters {
    /// Inputs stepped into the engine, by kind ([`INPUT_KINDS`] order; ticks included).
    pub inputs: [u64; INPUT_KINDS.len()],
    /// Engine outputs, by kind ([`OUTPUT_KINDS`] order).
    pub outputs: [u64; OUTPUT_KINDS.len()],
    /// Frames from systems other than the vehicle, or from its components other than the
    /// autopilot.
    pub other_system: u64,
    /// Commands/acks addressed to someone else, and our own frames.
    pub not_for_us: u64,
    /// Message types the engine does not use.
    pub unused: u64,
    /// Messages with invalid content (e.g. HIGHRES_IMU without its accel/gyro bits).
    pub invalid: u64,
    /// Frames whose payload would not parse.
    pub decode_errors: u64,
    /// Frames dropped for their signature (bad, replayed, too old; unsigned when required).
    pub signature_refused: u64,
    /// Frames with a valid signature.
    pub signed_valid: u64,
}

impl FeedCounters {
    /// All inputs stepped into the engine.
    pub fn inputs_total(&self) -> u64 {
        self.inputs.iter().sum()
    }
    /// Vehicle HEARTBEATs stepped into the engine.
    pub fn heartbeats(&self) -> u64 {
        INPUT_KINDS
            .iter()
            .position(|k| *k == "Heartbeat")
            .map_or(0, |i| self.inputs[i])
    }
    /// Ticks stepped into the engine.
    pub fn ticks(&self) -> u64 {
        self.inputs[input_kind(&Input::Tick)]
    }
    /// All engine outputs.
    pub fn outputs_total(&self) -> u64 {
        self.outputs.iter().sum()
    }
}

/// The engine's owner between the edges and [`Engine::step`] (see the module docs).
#[derive(Debug)]
pub struct Feeder {
    engine: Engine,
    cfg: FeedConfig,
    /// The tick base: time of the last input stepped (ticks included), or the start time.
    last_t_us: Option<u64>,
    counters: FeedCounters,
    out: Vec<Output>,
    /// Every `(t_us, input)` stepped, when asked for (live mode's test tap).
    inputs: Option<Vec<(u64, Input)>>,
    /// MAVLink 2 signing, when a key is set.
    signing: Option<Signing>,
    /// Drop unsigned frames too.
    require_signing: bool,
    /// Signature refusals since the last report, and when that was.
    refused_unreported: u64,
    last_refusal_report_us: Option<u64>,
}

impl Feeder {
    /// A feeder owning `engine`. A tick period of 0 is taken as 1 µs.
    pub fn new(engine: Engine, cfg: FeedConfig) -> Self {
        Self {
            engine,
            cfg: FeedConfig {
                tick_period_us: cfg.tick_period_us.max(1),
                ..cfg
            },
            last_t_us: None,
            counters: FeedCounters::default(),
            out: Vec::with_capacity(16),
            inputs: None,
            signing: None,
            require_signing: false,
            refused_unreported: 0,
            last_refusal_report_us: None,
        }
    }

    /// Check MAVLink 2 signatures with `signing` (None: no signing, signatures are not
    /// checked). With `require_signing`, unsigned frames are dropped too; otherwise they pass,
    /// but commands from them are unsigned (the engine's command policy decides).
    pub fn set_signing(&mut self, signing: Option<Signing>, require_signing: bool) {
        self.require_signing = require_signing && signing.is_some();
        self.signing = signing;
    }

    /// Sign an outgoing MAVLink 2 `frame` at `now_us` when a key is set (false otherwise).
    pub fn sign(&mut self, frame: &mut Vec<u8>, now_us: u64) -> bool {
        self.signing.as_mut().is_some_and(|s| s.sign(frame, now_us))
    }

    /// The signature verdict on `frame`: Ok(signed) to go on, Err(why) to drop it.
    fn check_signature(
        &mut self,
        rx_t_us: u64,
        frame: &RawFrame,
    ) -> Result<bool, SignatureRefusal> {
        let Some(s) = self.signing.as_mut() else {
            return Ok(false);
        };
        match s.verify(frame, rx_t_us) {
            Verdict::Valid => {
                self.counters.signed_valid += 1;
                Ok(true)
            }
            Verdict::Unsigned if !self.require_signing => Ok(false),
            Verdict::Unsigned => Err(SignatureRefusal::Unsigned),
            Verdict::BadSignature => Err(SignatureRefusal::BadSignature),
            Verdict::Replayed => Err(SignatureRefusal::Replayed),
            Verdict::TooOld => Err(SignatureRefusal::TooOld),
            Verdict::TooManyStreams => Err(SignatureRefusal::TooManyStreams),
        }
    }

    /// Count a refused frame; report the first of each [`SIGNATURE_REPORT_PERIOD_US`].
    fn refused(
        &mut self,
        rx_t_us: u64,
        frame: &RawFrame,
        reason: SignatureRefusal,
        out: &mut Vec<(u64, Output)>,
    ) {
        self.counters.signature_refused += 1;
        self.refused_unreported += 1;
        let due = self
            .last_refusal_report_us
            .is_none_or(|l| rx_t_us >= l.saturating_add(SIGNATURE_REPORT_PERIOD_US));
        if due {
            self.last_refusal_report_us = Some(rx_t_us);
            out.push((
                rx_t_us,
                Output::Event(Event::FramesRefused {
                    from_system: frame.system_id,
                    from_component: frame.component_id,
                    message: MessageId(frame.message_id),
                    reason,
                    dropped: std::mem::take(&mut self.refused_unreported),
                }),
            ));
        }
    }

    /// Ticks are due from `now_us` even before the first input (live mode at start).
    pub fn start(&mut self, now_us: u64) {
        if self.last_t_us.is_none() {
            self.last_t_us = Some(now_us);
        }
    }

    /// Keep a copy of every `(t_us, input)` stepped, for [`Feeder::take_inputs`].
    pub fn keep_inputs(&mut self, keep: bool) {
        self.inputs = keep.then(Vec::new);
    }

    /// The inputs stepped since the last call (empty unless [`Feeder::keep_inputs`]).
    pub fn take_inputs(&mut self) -> Vec<(u64, Input)> {
        self.inputs.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// A frame received at `rx_t_us`: due ticks first, then the frame (when it is an input
    /// for us). Outputs go to `out` with the time of the step that made them.
    pub fn on_frame(
        &mut self,
        rx_t_us: u64,
        frame: &RawFrame,
        out: &mut Vec<(u64, Output)>,
    ) -> Fed {
        self.idle(rx_t_us, out);
        let signed = match self.check_signature(rx_t_us, frame) {
            Ok(signed) => signed,
            Err(reason) => {
                self.refused(rx_t_us, frame, reason, out);
                return Fed::Refused(reason);
            }
        };
        let classified = match classify(&self.cfg.ids, frame) {
            Some(Classified { input, .. }) => input,
            None => match raw_command_ack(frame.message_id, frame.payload()) {
                // an ack the dialect's enums reject (ArduPilot's SET_MODE ack): its numbers
                Some(ack) => decode_ack(&self.cfg.ids, frame.system_id, frame.component_id, &ack),
                None => {
                    self.counters.decode_errors += 1;
                    return Fed::Undecodable;
                }
            },
        };
        match classified {
            Ok(mut input) => {
                match &mut input {
                    Input::Command(c) => c.signed = signed,
                    Input::Param(p) => p.signed = signed,
                    _ => {}
                }
                self.step(rx_t_us, &input, out);
                Fed::Input(input)
            }
            Err(why) => {
                let c = &mut self.counters;
                match why {
                    Ignored::OtherSystem | Ignored::OtherComponent => c.other_system += 1,
                    Ignored::NotForUs | Ignored::Own => c.not_for_us += 1,
                    Ignored::Unused => c.unused += 1,
                    Ignored::Invalid => c.invalid += 1,
                }
                Fed::Ignored(why)
            }
        }
    }

    /// The link went up or down at `t_us` (live mode only: a tlog holds no link events).
    pub fn on_link(&mut self, t_us: u64, event: LinkEvent, out: &mut Vec<(u64, Output)>) {
        self.idle(t_us, out);
        self.step(t_us, &Input::Link(event), out);
    }

    /// Time has passed: nothing stamped before `now_us` is still to come. Issues the ticks
    /// due before `now_us`.
    pub fn idle(&mut self, now_us: u64, out: &mut Vec<(u64, Output)>) {
        let Some(last) = self.last_t_us else {
            return;
        };
        let period = self.cfg.tick_period_us;
        let fill_end = last.saturating_add(MAX_TICK_FILL_US);
        let mut due = last.saturating_add(period);
        while now_us > due {
            if due > fill_end {
                // a silence longer than the fill: resume ticking from now
                self.last_t_us = Some(now_us);
                return;
            }
            self.step(due, &Input::Tick, out);
            due = due.saturating_add(period);
        }
    }

    /// When the next tick is due, µs (None before the first input or start).
    pub fn next_tick_us(&self) -> Option<u64> {
        self.last_t_us
            .map(|l| l.saturating_add(self.cfg.tick_period_us))
    }

    fn step(&mut self, t_us: u64, input: &Input, out: &mut Vec<(u64, Output)>) {
        self.last_t_us = Some(self.last_t_us.map_or(t_us, |l| l.max(t_us)));
        self.counters.inputs[input_kind(input)] += 1;
        if let Some(log) = self.inputs.as_mut() {
            log.push((t_us, input.clone()));
        }
        self.engine.step(t_us, input, &mut self.out);
        for o in self.out.drain(..) {
            self.counters.outputs[output_kind(&o)] += 1;
            out.push((t_us, o));
        }
    }

    /// What the feeder did so far.
    pub fn counters(&self) -> &FeedCounters {
        &self.counters
    }

    /// The addressing in use.
    pub fn ids(&self) -> &Addressing {
        &self.cfg.ids
    }

    /// The engine (read-only: only the feeder steps it).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The engine back.
    pub fn into_engine(self) -> Engine {
        self.engine
    }
}

#[cfg(test)]
mod tests;
