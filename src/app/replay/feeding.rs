//! Feeding: every tlog record to the one [`Feeder`] (record time is receive time), its outputs
//! to the caller; each record also to the [`Inspector`] and, with `--csv`, its input to the
//! CSV files.

use super::csv::CsvExport;
use super::inspect::Inspector;
use super::{ReplayError, ReplayOptions, ReplaySummary};
use crate::engine::types::Output;
use crate::engine::Engine;
use crate::feed::{Fed, Feeder};
use crate::io::tlog::{TlogEvent, TlogStats};
use crate::mav::decode::raw_command_ack;

/// Drives one replay; exposed so callers can feed records themselves (e.g. from a socket).
pub struct Replayer {
    /// The feeder, when the vehicle is known (else only the summary is built).
    feeder: Option<Feeder>,
    fed: Vec<(u64, Output)>,
    inspect: Inspector,
    csv: Option<CsvExport>,
}

impl Replayer {
    /// A replayer feeding `engine`, taking telemetry from `vehicle_system_id` (None: nothing
    /// reaches the engine, only the summary is built).
    pub fn new(
        engine: Engine,
        vehicle_system_id: Option<u8>,
        opts: &ReplayOptions,
    ) -> Result<Self, ReplayError> {
        if opts.tick_period_us == 0 {
            return Err(ReplayError::Option("tick period must be > 0".to_string()));
        }
        let feeder = vehicle_system_id.map(|v| {
            let mut f = Feeder::new(
                engine,
                crate::feed::FeedConfig {
                    ids: opts.addressing(v),
                    tick_period_us: opts.tick_period_us,
                },
            );
            let signing = opts
                .signing_key
                .clone()
                .map(|k| crate::mav::signing::Signing::new(k, opts.signing_link_id));
            f.set_signing(signing, opts.require_signing);
            f
        });
        let csv = match &opts.csv_dir {
            Some(d) => Some(CsvExport::create(d)?),
            None => None,
        };
        Ok(Self {
            feeder,
            fed: Vec::new(),
            inspect: Inspector::new(vehicle_system_id),
            csv,
        })
    }

    /// The feeder (None when no vehicle was found).
    pub fn feeder(&self) -> Option<&Feeder> {
        self.feeder.as_ref()
    }

    /// Feed one tlog event (record time is receive time).
    pub fn feed(
        &mut self,
        ev: &TlogEvent,
        on_output: &mut dyn FnMut(u64, &Output),
    ) -> Result<(), ReplayError> {
        self.inspect.see_record(ev);
        let t_us = ev.record().t_us;
        let fed = match (self.feeder.as_mut(), ev) {
            // an unknown message id is no input, but time passed
            (Some(f), TlogEvent::Unknown(_)) => {
                f.idle(t_us, &mut self.fed);
                None
            }
            (Some(f), TlogEvent::Record(rec)) => Some(f.on_frame(t_us, &rec.frame, &mut self.fed)),
            (None, TlogEvent::Unknown(_)) => None,
            (None, TlogEvent::Record(rec)) => {
                let f = &rec.frame;
                let raw_ack = || raw_command_ack(f.message_id, f.payload()).is_some();
                (f.decode().is_err() && !raw_ack()).then_some(Fed::Undecodable)
            }
        };
        for (t, o) in self.fed.drain(..) {
            on_output(t, &o);
        }
        let Some(fed) = fed else {
            return Ok(());
        };
        self.inspect.see_fed(ev.record(), &fed);
        if let (Fed::Input(input), Some(csv)) = (&fed, self.csv.as_mut()) {
            csv.row(t_us, input)?;
        }
        Ok(())
    }

    /// Close the replay: fold in the decoder counters and write the CSV files.
    pub fn finish(mut self, stats: &TlogStats) -> Result<ReplaySummary, ReplayError> {
        let mut summary = self.inspect.finish(stats, self.feeder.as_ref());
        if let Some(csv) = self.csv.take() {
            summary.csv_files = csv.finish()?;
        }
        Ok(summary)
    }
}
