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
mod tests {
    use super::*;
    use crate::engine::EngineConfig;
    use crate::mav::frame::{encode_v2, FrameDecoder, FrameEvent};
    use mavlink::dialects::ardupilotmega::{self as apm, MavAutopilot, MavType};

    const IDS: Addressing = Addressing {
        vehicle_system_id: 1,
        vehicle_component_id: 1,
        our_system_id: 1,
        our_component_id: 197,
    };

    fn frame(sys: u8, comp: u8, msg: &MavMessage) -> RawFrame {
        let mut dec = FrameDecoder::new();
        dec.push(&encode_v2(sys, comp, 0, msg));
        match dec.next_event() {
            Some(FrameEvent::Frame(f)) => f,
            other => panic!("{other:?}"),
        }
    }

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..Default::default()
        })
    }

    fn feeder(tick_period_us: u64) -> Feeder {
        let mut f = Feeder::new(
            Engine::new(EngineConfig::default(), None),
            FeedConfig {
                ids: IDS,
                tick_period_us,
            },
        );
        f.keep_inputs(true);
        f
    }

    fn tick_times(f: &mut Feeder) -> Vec<u64> {
        f.take_inputs()
            .into_iter()
            .filter(|(_, i)| *i == Input::Tick)
            .map(|(t, _)| t)
            .collect()
    }

    #[test]
    fn ticks_fill_silence_and_a_frame_at_the_deadline_wins() {
        let mut f = feeder(100);
        let mut out = Vec::new();
        let hb = frame(1, 1, &heartbeat());
        assert!(matches!(f.on_frame(1_000, &hb, &mut out), Fed::Input(_)));
        f.idle(1_100, &mut out); // exactly at the deadline: not yet
        assert!(tick_times(&mut f).is_empty());
        f.idle(1_350, &mut out);
        assert_eq!(tick_times(&mut f), [1_100, 1_200, 1_300]);
        // a frame from another system shows time passed, but is no input: the base stays
        f.on_frame(1_420, &frame(9, 1, &heartbeat()), &mut out);
        assert_eq!(tick_times(&mut f), [1_400]);
        f.on_frame(1_500, &hb, &mut out); // at the deadline: the frame, no tick
        assert!(tick_times(&mut f).is_empty());
        assert_eq!(f.next_tick_us(), Some(1_600));
        assert_eq!(f.counters().other_system, 1);
        assert_eq!(f.counters().ticks(), 4);
        assert_eq!(f.counters().inputs_total(), 6);
        assert!(out.iter().all(|(t, _)| *t >= 1_000));
    }

    #[test]
    fn no_ticks_before_the_first_input_unless_started() {
        let mut out = Vec::new();
        let mut f = feeder(100);
        f.idle(10_000, &mut out);
        assert!(tick_times(&mut f).is_empty() && out.is_empty());
        f.start(10_000);
        f.idle(10_250, &mut out);
        assert_eq!(tick_times(&mut f), [10_100, 10_200]);
        // our heartbeat goes out before the vehicle is heard
        assert!(out.iter().any(|(_, o)| matches!(o, Output::Heartbeat(_))));
    }

    #[test]
    fn a_long_silence_is_filled_up_to_the_cap_then_ticks_resume_from_now() {
        let mut out = Vec::new();
        let mut f = feeder(TICK_PERIOD_US);
        f.on_frame(0, &frame(1, 1, &heartbeat()), &mut out);
        let now = 3 * MAX_TICK_FILL_US;
        f.idle(now, &mut out);
        let ticks = tick_times(&mut f);
        assert_eq!(ticks.len() as u64, MAX_TICK_FILL_US / TICK_PERIOD_US);
        assert_eq!(ticks.last(), Some(&MAX_TICK_FILL_US));
        assert_eq!(f.next_tick_us(), Some(now + TICK_PERIOD_US));
    }

    #[test]
    fn kind_names_are_the_variant_names() {
        use crate::engine::types::{DaemonState, Severity};
        let outputs = [
            Output::Heartbeat(DaemonState::Standby),
            Output::StatusText {
                severity: Severity::Info,
                text: "x".into(),
            },
            Output::NamedValue {
                name: "QPN_SIG".into(),
                value: 1.0,
            },
            Output::Ack {
                to_system: 255,
                to_component: 190,
                command: 31010,
                result: 0,
            },
            Output::Event(crate::engine::event::Event::NoImu),
        ];
        for o in &outputs {
            let debug = format!("{o:?}");
            let variant = debug
                .split(|c: char| !c.is_alphanumeric() && c != '_')
                .next()
                .unwrap();
            assert_eq!(OUTPUT_KINDS[output_kind(o)], variant);
            // and the `output` tag of its JSON
            assert_eq!(serde_json::to_value(o).unwrap()["output"], variant);
        }
        for i in [Input::Tick, Input::RcOverride, Input::Link(LinkEvent::Up)] {
            let debug = format!("{i:?}");
            assert!(debug.starts_with(INPUT_KINDS[input_kind(&i)]), "{debug}");
        }
    }

    #[test]
    fn frames_are_classified_once_for_everyone() {
        let mut out = Vec::new();
        let mut f = feeder(TICK_PERIOD_US);
        // our own transmit side (a session recording)
        assert_eq!(
            f.on_frame(0, &frame(1, 197, &heartbeat()), &mut out),
            Fed::Ignored(Ignored::Own)
        );
        assert_eq!(f.counters().not_for_us, 1);
        assert_eq!(
            classify(&IDS, &frame(2, 1, &heartbeat())).map(|c| c.input),
            Some(Err(Ignored::OtherSystem))
        );
    }

    fn raw(bytes: &[u8]) -> RawFrame {
        let mut dec = FrameDecoder::new();
        dec.push(bytes);
        match dec.next_event() {
            Some(FrameEvent::Frame(f)) => f,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn ardupilot_set_mode_acks_decode_as_pymavlink_does() {
        // byte for byte from arducopter-4.5.5_sitl_gnss-outage.tlog (offset 1224342): the ack of
        // a SET_MODE message, `command` 11 (no MAV_CMD), to the ground station 255/190;
        // pymavlink decodes it, `mavlink` rejects the enum value
        let bytes = [
            0xfd, 0x0a, 0x00, 0x00, 0x1e, 0x01, 0x01, 0x4d, 0x00, 0x00, 0x0b, 0x00, 0x00, 0x00,
            0x00, 0x00, 0x00, 0x00, 0xff, 0xbe, 0xb1, 0x36,
        ];
        let f = raw(&bytes);
        assert!(f.decode().is_err(), "the dialect rejects command 11");
        let mut out = Vec::new();
        let mut feed = feeder(TICK_PERIOD_US);
        assert_eq!(
            feed.on_frame(0, &f, &mut out),
            Fed::Ignored(Ignored::NotForUs)
        );
        assert_eq!(feed.counters().decode_errors, 0);
        // the same ack to us, trimmed as MAVLink 2 sends it (no target bytes would be 0 = all)
        let mut to_us = bytes[..20].to_vec();
        to_us[18] = 1;
        to_us[19] = 197;
        let crc = crate::mav::frame::mavlink_crc(&to_us[1..], 143);
        to_us.extend_from_slice(&crc.to_le_bytes());
        assert_eq!(
            feed.on_frame(1, &raw(&to_us), &mut out),
            Fed::Input(Input::CommandAck(crate::engine::types::CommandAck {
                command: 11,
                result: 0
            }))
        );
    }

    fn signed_frame(key: &str, sys: u8, comp: u8, msg: &MavMessage, t_us: u64) -> RawFrame {
        use crate::mav::signing::{Signing, SigningKey};
        let mut bytes = encode_v2(sys, comp, 0, msg);
        Signing::new(SigningKey::from_passphrase(key), 3).sign(&mut bytes, t_us);
        let mut dec = FrameDecoder::new();
        dec.push(&bytes);
        match dec.next_event() {
            Some(FrameEvent::Frame(f)) => f,
            other => panic!("{other:?}"),
        }
    }

    fn deny_command() -> MavMessage {
        MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: 1.0,
            command: apm::MavCmd::MAV_CMD_USER_1,
            target_system: 1,
            target_component: 197,
            ..Default::default()
        })
    }

    #[test]
    fn signatures_mark_commands_drop_bad_frames_and_report_once_per_period() {
        use crate::mav::signing::{Signing, SigningKey};
        const T: u64 = 1_765_000_000_000_000;
        let mut f = feeder(100_000);
        f.set_signing(
            Some(Signing::new(SigningKey::from_passphrase("k"), 0)),
            false,
        );
        let mut out = Vec::new();
        // unsigned telemetry passes; an unsigned command is an unsigned input
        assert!(matches!(
            f.on_frame(T, &frame(1, 1, &heartbeat()), &mut out),
            Fed::Input(_)
        ));
        let Fed::Input(Input::Command(c)) =
            f.on_frame(T + 1, &frame(255, 190, &deny_command()), &mut out)
        else {
            panic!("not a command")
        };
        assert!(!c.signed);
        let good = signed_frame("k", 255, 190, &deny_command(), T + 2);
        let Fed::Input(Input::Command(c)) = f.on_frame(T + 2, &good, &mut out) else {
            panic!("not a command")
        };
        assert!(c.signed);
        // the same signed frame again is a replay; another key is a bad signature
        assert_eq!(
            f.on_frame(T + 3, &good, &mut out),
            Fed::Refused(SignatureRefusal::Replayed)
        );
        let bad = signed_frame("other", 255, 190, &deny_command(), T + 4);
        for k in 0..10 {
            assert_eq!(
                f.on_frame(T + 4 + k, &bad, &mut out),
                Fed::Refused(SignatureRefusal::BadSignature)
            );
        }
        assert_eq!(f.counters().signature_refused, 11);
        assert_eq!(f.counters().signed_valid, 1);
        let reports: Vec<u64> = out
            .iter()
            .filter_map(|(_, o)| match o {
                Output::Event(Event::FramesRefused { dropped, .. }) => Some(*dropped),
                _ => None,
            })
            .collect();
        assert_eq!(reports, vec![1], "one report in the period");
        f.on_frame(T + 10_000_000, &bad, &mut out);
        let last = out.iter().rev().find_map(|(_, o)| match o {
            Output::Event(Event::FramesRefused { dropped, .. }) => Some(*dropped),
            _ => None,
        });
        assert_eq!(
            last,
            Some(11),
            "the next report counts what was dropped since"
        );
        // require_signing: unsigned frames are dropped too
        f.set_signing(
            Some(Signing::new(SigningKey::from_passphrase("k"), 0)),
            true,
        );
        assert_eq!(
            f.on_frame(T + 20_000_000, &frame(1, 1, &heartbeat()), &mut out),
            Fed::Refused(SignatureRefusal::Unsigned)
        );
        // and without a key nothing is checked
        f.set_signing(None, true);
        assert!(matches!(
            f.on_frame(T + 20_000_001, &bad, &mut out),
            Fed::Input(_)
        ));
    }
}
