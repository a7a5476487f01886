//! Inspection: what a tlog holds, record by record — frames by type and source, the vehicle's
//! rates, gaps and sensor-clock timing, the GNSS fix over time, the autopilot's clock, what
//! could not be used — folded into a [`ReplaySummary`] at the end, with what the engine's
//! feeder and model did. Bounded whatever the file holds (see [`MAX_LISTED_SOURCES`]).

use super::summary::{
    fix_number, imu_source_name, type_key, FcTime, FixInterval, Gap, GapSummary, ModelRun,
    RateSummary, ReplaySummary, SensorTiming, SourceSummary, GAPS_KEPT, GAP_STREAMS,
    MAX_LISTED_SOURCES, MIN_IMU_RATE_SHARE, OTHER_UNKNOWN_ID,
};
use crate::engine::types::{FixType, ImuSource, Input};
use crate::engine::Engine;
use crate::feed::{Fed, Feeder, INPUT_KINDS, OUTPUT_KINDS};
use crate::io::tlog::{TlogEvent, TlogRecord, TlogStats, MAX_LISTED_UNKNOWN_IDS};
use crate::mav::decode::Ignored;
use std::collections::BTreeMap;

/// The summary being built: per-record counters keyed by ids and static names; the summary's
/// String-keyed maps are built from them once, in [`Inspector::finish`].
pub(super) struct Inspector {
    vehicle_system_id: Option<u8>,
    summary: ReplaySummary,
    by_id: BTreeMap<u32, u64>,
    by_source: BTreeMap<(u8, u8), SourceCounts>,
    /// Sources beyond the first [`MAX_LISTED_SOURCES`], together.
    other_sources: SourceCounts,
    /// Unknown ids counted one by one in `by_id` so far.
    listed_unknown: usize,
    decode_errors_by_id: BTreeMap<u32, u64>,
    unused_by_id: BTreeMap<u32, u64>,
    streams: BTreeMap<u32, StreamTrack>,
    sensor: Vec<(SensorKey, SensorTrack)>,
    /// (record µs, ATTITUDE `time_boot_ms` µs) of the vehicle: the FC clock.
    fc_clock: Vec<(u64, u64)>,
}

impl Inspector {
    /// Streams are tracked for `vehicle_system_id` (None: only the counts by type and source).
    pub(super) fn new(vehicle_system_id: Option<u8>) -> Self {
        Self {
            vehicle_system_id,
            summary: ReplaySummary {
                vehicle_system_id,
                ..Default::default()
            },
            by_id: BTreeMap::new(),
            by_source: BTreeMap::new(),
            other_sources: SourceCounts::default(),
            listed_unknown: 0,
            decode_errors_by_id: BTreeMap::new(),
            unused_by_id: BTreeMap::new(),
            streams: BTreeMap::new(),
            sensor: Vec::new(),
            fc_clock: Vec::new(),
        }
    }

    /// Count one record, before it is fed.
    pub(super) fn see_record(&mut self, ev: &TlogEvent) {
        let rec = ev.record();
        let t_us = rec.t_us;
        let frame = &rec.frame;
        if self.summary.records == 0 {
            self.summary.first_t_us = t_us;
        }
        self.summary.records += 1;
        self.summary.last_t_us = t_us;
        let id = frame.message_id;
        // bounded: at most MAX_LISTED_UNKNOWN_IDS unknown ids and MAX_LISTED_SOURCES sources
        // are keyed one by one (a file may hold millions of distinct ones)
        let mut key = id;
        if matches!(ev, TlogEvent::Unknown(_)) && !self.by_id.contains_key(&id) {
            if self.listed_unknown < MAX_LISTED_UNKNOWN_IDS {
                self.listed_unknown += 1;
            } else {
                key = OTHER_UNKNOWN_ID;
            }
        }
        bump(&mut self.by_id, key);
        let source = (frame.system_id, frame.component_id);
        let src =
            if self.by_source.len() < MAX_LISTED_SOURCES || self.by_source.contains_key(&source) {
                self.by_source.entry(source).or_default()
            } else {
                &mut self.other_sources
            };
        src.frames += 1;
        bump(&mut src.by_id, key);
    }

    /// What the feeder made of a record's frame.
    pub(super) fn see_fed(&mut self, rec: &TlogRecord, fed: &Fed) {
        let (t_us, id) = (rec.t_us, rec.frame.message_id);
        if *fed == Fed::Undecodable {
            self.summary.bad.decode_errors += 1;
            bump(&mut self.decode_errors_by_id, id);
            return;
        }
        if Some(rec.frame.system_id) == self.vehicle_system_id {
            self.streams
                .entry(id)
                .or_insert_with(|| StreamTrack::new(id))
                .see(t_us);
        }
        match fed {
            Fed::Input(input) => match input {
                Input::Imu(i) => self.see_sensor(SensorKey::Imu(i.source), i.sensor_t_us),
                Input::Gnss(g) => {
                    self.see_sensor(SensorKey::Gps, g.sensor_t_us);
                    self.see_fix(t_us, g.fix, g.satellites);
                }
                Input::Attitude(a) => self.fc_clock.push((t_us, a.boot_t_us)),
                _ => {}
            },
            Fed::Ignored(Ignored::Unused) => bump(&mut self.unused_by_id, id),
            Fed::Ignored(_) | Fed::Undecodable | Fed::Refused(_) => {}
        }
    }

    fn see_sensor(&mut self, key: SensorKey, sensor_us: u64) {
        let i = match self.sensor.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                self.sensor.push((key, SensorTrack::default()));
                self.sensor.len() - 1
            }
        };
        self.sensor[i].1.see(sensor_us);
    }

    fn see_fix(&mut self, t_us: u64, fix: FixType, sats: Option<u8>) {
        let fix_type = fix_number(fix);
        let minmax = |a: Option<u8>, b: Option<u8>, f: fn(u8, u8) -> u8| match (a, b) {
            (Some(x), Some(y)) => Some(f(x, y)),
            (x, None) => x,
            (None, y) => y,
        };
        match self.summary.gnss_fix.last_mut() {
            Some(iv) if iv.fix_type == fix_type => {
                iv.to_t_us = t_us;
                iv.satellites_min = minmax(iv.satellites_min, sats, u8::min);
                iv.satellites_max = minmax(iv.satellites_max, sats, u8::max);
                iv.reports += 1;
            }
            _ => self.summary.gnss_fix.push(FixInterval {
                from_t_us: t_us,
                to_t_us: t_us,
                from_s: 0.0,
                to_s: 0.0,
                from_fc_s: None,
                to_fc_s: None,
                fix_type,
                fix_name: format!("{fix:?}"),
                satellites_min: sats,
                satellites_max: sats,
                reports: 1,
            }),
        }
    }

    /// The summary: the counters folded in with the decoder's `stats` and what `feeder` (if
    /// any) counted and its model did.
    pub(super) fn finish(mut self, stats: &TlogStats, feeder: Option<&Feeder>) -> ReplaySummary {
        let s = &mut self.summary;
        s.by_type = named(&self.by_id);
        s.by_source = self
            .by_source
            .iter()
            .map(|(&(sys, comp), c)| {
                let src = SourceSummary {
                    frames: c.frames,
                    by_type: named(&c.by_id),
                };
                (format!("{sys}/{comp}"), src)
            })
            .collect();
        if self.other_sources.frames > 0 {
            s.by_source.insert(
                "other".to_string(),
                SourceSummary {
                    frames: self.other_sources.frames,
                    by_type: named(&self.other_sources.by_id),
                },
            );
        }
        s.bad.decode_errors_by_type = named(&self.decode_errors_by_id);
        s.engine.unused = named(&self.unused_by_id);
        if let Some(c) = feeder.map(Feeder::counters) {
            // kinds seen, by name
            let by_kind = |names: &[&str], n: &[u64]| -> BTreeMap<String, u64> {
                names
                    .iter()
                    .zip(n)
                    .filter(|(_, &n)| n > 0)
                    .map(|(k, &n)| (k.to_string(), n))
                    .collect()
            };
            s.engine.inputs = by_kind(&INPUT_KINDS, &c.inputs);
            s.engine.outputs = by_kind(&OUTPUT_KINDS, &c.outputs);
            s.engine.other_system = c.other_system;
            s.engine.not_for_us = c.not_for_us;
            s.engine.invalid = c.invalid;
        }
        s.v1_frames = stats.v1_frames;
        s.v2_frames = stats.v2_frames;
        s.signed_frames = stats.signed_frames;
        s.duration_s = (s.last_t_us.saturating_sub(s.first_t_us)) as f64 * 1e-6;
        s.bad.bad_crc = stats.bad_crc;
        s.bad.unknown_by_id = stats.unknown_by_id.clone();
        s.bad.unknown_ids_unlisted = stats.unknown_ids_unlisted;
        s.bad.unknown_records_unlisted = stats.unknown_records_unlisted;
        s.bad.skipped_bytes = stats.skipped_bytes;
        s.bad.resyncs = stats.resyncs;
        s.bad.first_skip_offset = stats.first_skip_offset;
        s.bad.bad_time = stats.bad_time;
        s.bad.time_jumps = stats.time_jumps;
        s.bad.truncated_tail = stats.truncated_tail;
        let t0 = s.first_t_us;
        let rel = |t: u64| (t.saturating_sub(t0)) as f64 * 1e-6;
        let clock = crate::eval::outages::FcClock::new(&self.fc_clock);
        let fc_rel = |t: u64| clock.as_ref().map(|c| c.fc_s(t) - c.fc_s(t0));
        if let Some(c) = &clock {
            let duration_s = c.fc_s(s.last_t_us) - c.fc_s(t0);
            if s.duration_s > 0.0 && duration_s > 0.0 {
                s.fc_time = Some(FcTime {
                    duration_s,
                    speedup: duration_s / s.duration_s,
                });
            }
        }
        let speedup = s.fc_time.map(|fc| fc.speedup);
        for iv in &mut s.gnss_fix {
            iv.from_s = rel(iv.from_t_us);
            iv.to_s = rel(iv.to_t_us);
        }
        for (&id, st) in &mut self.streams {
            let name = type_key(id);
            let span_us = st.last_t_us - st.first_t_us;
            let rate_hz = if st.count > 1 && span_us > 0 {
                (st.count - 1) as f64 / (span_us as f64 * 1e-6)
            } else {
                0.0
            };
            s.rates.insert(
                name.clone(),
                RateSummary {
                    count: st.count,
                    first_t_us: st.first_t_us,
                    last_t_us: st.last_t_us,
                    rate_hz,
                },
            );
            if st.keep_gaps && st.count > 0 {
                st.gaps_us.sort_unstable();
                let median_ms = st
                    .gaps_us
                    .get(st.gaps_us.len() / 2)
                    .map(|&g| g as f64 * 1e-3)
                    .unwrap_or(0.0);
                s.gaps.insert(
                    name,
                    GapSummary {
                        count: st.count,
                        median_ms,
                        median_fc_ms: speedup.map(|x| median_ms * x),
                        largest: st
                            .largest
                            .iter()
                            .map(|&(gap_us, after)| Gap {
                                after_t_us: after,
                                after_s: rel(after),
                                gap_ms: gap_us as f64 * 1e-3,
                                after_fc_s: fc_rel(after),
                                gap_fc_ms: fc_rel(after.saturating_add(gap_us))
                                    .zip(fc_rel(after))
                                    .map(|(b, a)| (b - a) * 1e3),
                            })
                            .collect(),
                    },
                );
            }
        }
        for (key, st) in &mut self.sensor {
            s.sensor_timing.insert(key.name(), st.summary());
        }
        for iv in &mut s.gnss_fix {
            iv.from_fc_s = fc_rel(iv.from_t_us);
            iv.to_fc_s = fc_rel(iv.to_t_us);
        }
        if let Some(engine) = feeder.map(Feeder::engine) {
            s.model = model_run(engine, &s.sensor_timing, &s.rates);
        }
        s.warnings = warnings(s);
        self.summary
    }
}

/// What the engine's model did, from its navigator's counters.
fn model_run(
    engine: &Engine,
    timing: &BTreeMap<String, SensorTiming>,
    rates: &BTreeMap<String, RateSummary>,
) -> Option<ModelRun> {
    let nav = engine.nav();
    let spec = nav.window_spec()?;
    let w = nav.window_stats().unwrap_or_default();
    let stats = nav.stats();
    let imu_source = nav.window_source().map(imu_source_name);
    // by the autopilot's clock; where that is unknown (its time went back: a reboot, or
    // stamps out of order), by record time
    let imu_rate_hz = imu_source.as_ref().and_then(|n| {
        let sensor = timing.get(n).map(|t| t.rate_hz).filter(|&r| r > 0.0);
        sensor.or_else(|| rates.get(n).map(|r| r.rate_hz))
    });
    Some(ModelRun {
        rate_hz: spec.rate_hz,
        window_len: spec.len,
        stride: spec.stride,
        imu_source,
        imu_rate_hz,
        samples_in: w.samples_in,
        windows: w.windows,
        inferences: stats.windows,
        failed: stats.failed_windows,
        unlike_training: stats.ood_windows,
        gaps: w.gaps,
        time_reversals: w.time_reversals,
        dropped_samples: w.non_finite + w.bad_time + w.other_source,
    })
}

/// The summary's warnings: an IMU slower than the model (the windows it needs cannot form),
/// a model that never ran or failed.
fn warnings(s: &ReplaySummary) -> Vec<String> {
    let mut out = Vec::new();
    let Some(m) = &s.model else {
        return out;
    };
    match (&m.imu_source, m.imu_rate_hz) {
        (Some(src), Some(rate)) if rate < m.rate_hz * MIN_IMU_RATE_SHARE => out.push(format!(
            "{src} runs at {rate:.2} Hz, below the model's {:.0} Hz: \
             {} of {} samples restarted the window on a gap, {} windows formed",
            m.rate_hz, m.gaps, m.samples_in, m.windows
        )),
        (None, _) => out.push("no IMU sample reached the model".to_string()),
        _ => {}
    }
    if m.samples_in > 0 && m.inferences == 0 {
        out.push(format!(
            "the model ran on no window ({} IMU samples in, a window is {} samples at {:.0} Hz)",
            m.samples_in, m.window_len, m.rate_hz
        ));
    }
    if m.failed > 0 {
        out.push(format!(
            "{} of {} inferences failed (windows dropped)",
            m.failed, m.inferences
        ));
    }
    out
}

struct StreamTrack {
    /// One of [`GAP_STREAMS`]: keep its gaps.
    keep_gaps: bool,
    count: u64,
    first_t_us: u64,
    last_t_us: u64,
    gaps_us: Vec<u64>,
    largest: Vec<(u64, u64)>, // (gap_us, after_t_us)
}

impl StreamTrack {
    fn new(message_id: u32) -> Self {
        Self {
            keep_gaps: GAP_STREAMS.contains(&type_key(message_id).as_str()),
            count: 0,
            first_t_us: 0,
            last_t_us: 0,
            gaps_us: Vec::new(),
            largest: Vec::with_capacity(GAPS_KEPT + 1),
        }
    }

    fn see(&mut self, t_us: u64) {
        if self.count == 0 {
            self.first_t_us = t_us;
        } else if self.keep_gaps {
            let gap = t_us.saturating_sub(self.last_t_us);
            self.gaps_us.push(gap);
            // largest first; ties: earliest first (the order a sort of all gaps would give)
            let new = (gap, self.last_t_us);
            let at = self
                .largest
                .partition_point(|&(g, a)| g > new.0 || (g == new.0 && a <= new.1));
            if at < GAPS_KEPT {
                self.largest.insert(at, new);
                self.largest.truncate(GAPS_KEPT);
            }
        }
        self.count += 1;
        self.last_t_us = t_us;
    }
}

#[derive(Default)]
struct SensorTrack {
    first_us: Option<u64>,
    last_us: u64,
    max_us: u64,
    count: u64,
    steps_us: Vec<u64>,
    backwards: u64,
}

impl SensorTrack {
    fn see(&mut self, sensor_us: u64) {
        if self.first_us.is_none() {
            self.first_us = Some(sensor_us);
            self.max_us = sensor_us;
        } else if sensor_us < self.last_us {
            self.backwards += 1;
        } else {
            self.steps_us.push(sensor_us - self.last_us);
        }
        self.max_us = self.max_us.max(sensor_us);
        self.count += 1;
        self.last_us = sensor_us;
    }

    fn summary(&mut self) -> SensorTiming {
        self.steps_us.sort_unstable();
        let span_us = self.max_us.saturating_sub(self.first_us.unwrap_or(0));
        SensorTiming {
            count: self.count,
            rate_hz: if self.count > 1 && span_us > 0 && self.backwards == 0 {
                (self.count - 1) as f64 / (span_us as f64 * 1e-6)
            } else {
                0.0
            },
            median_ms: self
                .steps_us
                .get(self.steps_us.len() / 2)
                .map(|&g| g as f64 * 1e-3)
                .unwrap_or(0.0),
            max_ms: self
                .steps_us
                .last()
                .map(|&g| g as f64 * 1e-3)
                .unwrap_or(0.0),
            backwards: self.backwards,
            repeats: self.steps_us.iter().take_while(|&&g| g == 0).count() as u64,
        }
    }
}

/// Frames from one (system, component), by message id.
#[derive(Default)]
struct SourceCounts {
    frames: u64,
    by_id: BTreeMap<u32, u64>,
}

/// A stream whose sensor-clock timing the summary reports.
#[derive(Clone, Copy, PartialEq, Eq)]
enum SensorKey {
    Imu(ImuSource),
    Gps,
}

impl SensorKey {
    fn name(self) -> String {
        match self {
            SensorKey::Imu(s) => imu_source_name(s),
            SensorKey::Gps => "GPS_RAW_INT".to_string(),
        }
    }
}

/// Add one to `map[key]`.
fn bump<K: Ord>(map: &mut BTreeMap<K, u64>, key: K) {
    *map.entry(key).or_insert(0) += 1;
}

/// `by id` counts as the summary's `by name` counts.
fn named(by_id: &BTreeMap<u32, u64>) -> BTreeMap<String, u64> {
    by_id.iter().map(|(&id, &n)| (type_key(id), n)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn largest_gaps_match_a_full_sort() {
        // gaps with ties, out of order: the kept top 3 equal sorting all of them
        let times = [0u64, 10, 30, 40, 60, 61, 81, 100, 130, 160, 161];
        let mut st = StreamTrack::new(27); // RAW_IMU keeps gaps
        for &t in &times {
            st.see(t);
        }
        let mut all: Vec<(u64, u64)> = times.windows(2).map(|w| (w[1] - w[0], w[0])).collect();
        all.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        all.truncate(GAPS_KEPT);
        assert_eq!(st.largest, all);
    }
}
