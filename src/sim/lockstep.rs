//! The daemon's engine and the simulator in one process on one virtual clock, every message crossing as MAVLink bytes both ways: deterministic and much faster than real time.
//!
//! Each physics step the simulator advances, its messages are encoded, framed and decoded
//! exactly as a link would ([`crate::mav::frame`]) and handed to the same [`Feeder`] live
//! mode uses, with the simulated time as receive time (the feeder decodes, addresses and
//! ticks, by its one rule, after every simulated step); the engine's outputs go back through
//! [`crate::mav::encode`] and the framer to [`Sim::handle`]. Used by `quadposnet demo --fast`
//! and the lock-step integration tests.

use super::Sim;
use crate::engine::types::Output;
use crate::engine::Engine;
use crate::feed::{Fed, FeedConfig, Feeder, TICK_PERIOD_US};
use crate::mav::decode::Addressing;
use crate::mav::encode::encode;
use crate::mav::frame::{encode_v2, FrameDecoder, FrameEvent};

/// Engine clock offset: engine time = sim time + this (so it never starts at zero), µs.
pub const ENGINE_EPOCH_US: u64 = 1_000_000;

/// Simulator + engine on one clock.
pub struct Lockstep {
    /// The simulator.
    pub sim: Sim,
    /// The daemon's engine, behind its feeder.
    pub feeder: Feeder,
    ids: Addressing,
    to_engine: FrameDecoder,
    to_sim: FrameDecoder,
    seq_sim: u8,
    seq_eng: u8,
    pending_engine_out: Vec<(u64, Output)>,
    /// Every engine output with its engine time (when `keep_outputs`).
    pub outputs: Vec<(u64, Output)>,
    /// Keep engine outputs in [`Lockstep::outputs`].
    pub keep_outputs: bool,
    /// Frames that failed to decode on either side.
    pub decode_errors: u64,
    /// Scripted link silence, sim time: nothing crosses in either direction inside.
    pub silence: Vec<super::autopilot::Interval>,
}

impl Lockstep {
    /// Wire `sim` and `engine`; `ids` are the daemon's addressing (vehicle sysid = the sim's).
    pub fn new(sim: Sim, engine: Engine, ids: Addressing) -> Self {
        let feeder = Feeder::new(
            engine,
            FeedConfig {
                ids,
                tick_period_us: TICK_PERIOD_US,
            },
        );
        Self {
            sim,
            feeder,
            ids,
            to_engine: FrameDecoder::new(),
            to_sim: FrameDecoder::new(),
            seq_sim: 0,
            seq_eng: 0,
            pending_engine_out: Vec::new(),
            outputs: Vec::new(),
            keep_outputs: true,
            decode_errors: 0,
            silence: Vec::new(),
        }
    }

    /// Deliver `msg` to the engine now, as if sent by (`from_system`, `from_component`)
    /// (e.g. a ground station's RC_CHANNELS_OVERRIDE or COMMAND_LONG). Engine outputs it
    /// causes go to the simulator on the next step.
    pub fn inject_to_engine(
        &mut self,
        from_system: u8,
        from_component: u8,
        msg: &mavlink::dialects::ardupilotmega::MavMessage,
    ) {
        let te = self.sim.t_us() + ENGINE_EPOCH_US;
        let bytes = encode_v2(from_system, from_component, 0, msg);
        let mut dec = FrameDecoder::new();
        dec.push(&bytes);
        while let Some(FrameEvent::Frame(f)) = dec.next_event() {
            if self.feeder.on_frame(te, &f, &mut self.pending_engine_out) == Fed::Undecodable {
                self.decode_errors += 1;
            }
        }
    }

    /// The daemon's engine.
    pub fn engine(&self) -> &Engine {
        self.feeder.engine()
    }

    /// Run until sim time `until_us`, calling `each_s` about once per simulated second.
    pub fn run_until(&mut self, until_us: u64, mut each_s: impl FnMut(&Sim, &Engine)) {
        let (sys, comp) = (
            self.sim.cfg.autopilot.system_id,
            self.sim.cfg.autopilot.component_id,
        );
        let mut sim_out = Vec::new();
        let mut eng_out = Vec::new();
        let mut next_report = self.sim.t_us() + 1_000_000;
        while self.sim.t_us() + self.sim.dt_us <= until_us {
            let t = self.sim.t_us() + self.sim.dt_us;
            self.sim.advance(t, &mut sim_out);
            let te = t + ENGINE_EPOCH_US;
            let quiet = self.silence.iter().any(|s| s.contains_us(t));
            eng_out.append(&mut self.pending_engine_out);
            if quiet {
                sim_out.clear();
            }
            for m in sim_out.drain(..) {
                let bytes = encode_v2(sys, comp, self.seq_sim, &m);
                self.seq_sim = self.seq_sim.wrapping_add(1);
                self.to_engine.push(&bytes);
                while let Some(ev) = self.to_engine.next_event() {
                    let FrameEvent::Frame(f) = ev else { continue };
                    if self.feeder.on_frame(te, &f, &mut eng_out) == Fed::Undecodable {
                        self.decode_errors += 1;
                    }
                }
            }
            // this simulated step is over: the ticks due before it go out
            self.feeder.idle(te, &mut eng_out);
            let mut replies = Vec::new();
            // outputs cross at this step's time (those of an injection made just before, too)
            for (_, o) in eng_out.drain(..) {
                let m = if quiet {
                    None
                } else {
                    encode(&o, &self.ids, (te / 1000) as u32)
                };
                if let Some(m) = m {
                    let bytes = encode_v2(
                        self.ids.our_system_id,
                        self.ids.our_component_id,
                        self.seq_eng,
                        &m,
                    );
                    self.seq_eng = self.seq_eng.wrapping_add(1);
                    self.to_sim.push(&bytes);
                    while let Some(ev) = self.to_sim.next_event() {
                        let FrameEvent::Frame(f) = ev else { continue };
                        match f.decode() {
                            Ok(msg) => {
                                self.sim
                                    .handle(f.system_id, f.component_id, &msg, &mut replies)
                            }
                            Err(_) => self.decode_errors += 1,
                        }
                    }
                }
                if self.keep_outputs {
                    self.outputs.push((te, o));
                }
            }
            // replies (ACKs) reach the engine on the next step, like a link's latency
            sim_out.extend(replies);
            if t >= next_report {
                next_report += 1_000_000;
                each_s(&self.sim, self.feeder.engine());
            }
        }
    }
}
