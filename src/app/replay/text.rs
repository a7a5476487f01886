//! Rendering: the summary as text (the default output) or pretty JSON (`--json`), and one
//! engine output as a JSON line (`--outputs`).

use super::summary::{Gap, ReplaySummary, SPEEDUP_REPORTED};
use crate::engine::types::Output;
use serde::Serialize;
use std::fmt::Write as _;

/// One JSON line for an engine output: `{"t_us":…,"output":"<variant>","value":<typed fields>}`
/// (events: `"value":{"event":"<name>",…}`). Floats are written in their shortest round-trip
/// form, so lines are exact and stable.
pub fn output_jsonl(t_us: u64, output: &Output) -> String {
    #[derive(Serialize)]
    struct Line<'a> {
        t_us: u64,
        #[serde(flatten)]
        output: &'a Output,
    }
    serde_json::to_string(&Line { t_us, output })
        .unwrap_or_else(|e| format!("{{\"t_us\":{t_us},\"error\":{:?}}}", e.to_string()))
}

fn fmt_t(t_us: u64) -> String {
    // UTC date-time of a UNIX µs stamp, e.g. 2024-05-01T12:00:00.123Z
    let secs = t_us / 1_000_000;
    let ms = (t_us % 1_000_000) / 1000;
    match crate::io::tlog::civil_utc(secs) {
        Some((y, mo, d, h, mi, s)) => {
            format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
        }
        None => format!("{t_us} µs (past year 9999)"),
    }
}

impl ReplaySummary {
    /// Pretty JSON (the `--json` output).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }

    /// Human-readable summary (the default output).
    pub fn to_text(&self) -> String {
        let mut o = String::new();
        let speedup_shown = self
            .fc_time
            .is_some_and(|fc| (fc.speedup - 1.0).abs() > SPEEDUP_REPORTED);
        let _ = writeln!(o, "file        {} ({} bytes)", self.file, self.bytes);
        let _ = writeln!(
            o,
            "records     {} (v1 {}, v2 {}, signed {})",
            self.records, self.v1_frames, self.v2_frames, self.signed_frames
        );
        if self.records > 0 {
            let fc = match self.fc_time {
                Some(fc) if speedup_shown => format!(
                    "; {:.1} s of FC time: recorded at ×{:.2} (SITL speed-up)",
                    fc.duration_s, fc.speedup
                ),
                _ => String::new(),
            };
            let _ = writeln!(
                o,
                "time        {} .. {} ({:.1} s{fc})",
                fmt_t(self.first_t_us),
                fmt_t(self.last_t_us),
                self.duration_s
            );
        }
        let _ = match (self.vehicle_system_id, self.vehicle_id_source) {
            (Some(v), Some(src)) => writeln!(o, "vehicle     system {v} ({src:?})"),
            _ => writeln!(
                o,
                "vehicle     not found: no autopilot HEARTBEAT; pass --vehicle-sysid"
            ),
        };
        let _ = writeln!(o, "\nframes by source");
        for (k, s) in &self.by_source {
            let _ = writeln!(o, "  {k:<8} {:>8}", s.frames);
        }
        let _ = writeln!(o, "\nframes by type (all sources) | vehicle rate");
        for (k, n) in &self.by_type {
            match self.rates.get(k) {
                Some(r) => {
                    let _ = writeln!(o, "  {k:<28} {n:>8}   {:>8.2} Hz", r.rate_hz);
                }
                None => {
                    let _ = writeln!(o, "  {k:<28} {n:>8}");
                }
            }
        }
        if !self.gaps.is_empty() {
            // a sped-up log: the same gaps on the FC axis (the one its GNSS fix list and
            // score use, and `--deny-time fc` takes)
            let fc_axis = self.fc_time.filter(|_| speedup_shown);
            match fc_axis {
                Some(fc) => {
                    let _ = writeln!(
                        o,
                        "\ngaps (FC time; log recorded at ×{:.2})  median   largest (at FC s)",
                        fc.speedup
                    );
                }
                None => {
                    let _ = writeln!(o, "\ngaps (record time)         median   largest (at s)");
                }
            }
            for (k, g) in &self.gaps {
                let on_fc = |x: &Gap| match (fc_axis, x.gap_fc_ms, x.after_fc_s) {
                    (Some(_), Some(ms), Some(at)) => (ms, at),
                    _ => (x.gap_ms, x.after_s),
                };
                let largest: Vec<String> = g
                    .largest
                    .iter()
                    .map(|x| {
                        let (ms, at) = on_fc(x);
                        format!("{ms:.1} ms @{at:.1}")
                    })
                    .collect();
                let median_ms = match (fc_axis, g.median_fc_ms) {
                    (Some(_), Some(ms)) => ms,
                    _ => g.median_ms,
                };
                let _ = writeln!(o, "  {k:<22} {median_ms:>8.1} ms  {}", largest.join(", "));
            }
        }
        if !self.sensor_timing.is_empty() {
            let _ = writeln!(
                o,
                "\nsensor time (autopilot clock)   rate     median      max  backwards  repeats"
            );
            for (k, t) in &self.sensor_timing {
                let _ = writeln!(
                    o,
                    "  {k:<22} {:>8.2} Hz {:>7.2} ms {:>7.1} ms  {:>9}  {:>7}",
                    t.rate_hz, t.median_ms, t.max_ms, t.backwards, t.repeats
                );
            }
        }
        if !self.gnss_fix.is_empty() {
            let _ = writeln!(o, "\nGNSS fix over time");
            for iv in &self.gnss_fix {
                let sats = match (iv.satellites_min, iv.satellites_max) {
                    (Some(a), Some(b)) if a == b => format!("{a} sats"),
                    (Some(a), Some(b)) => format!("{a}-{b} sats"),
                    _ => "sats unknown".to_string(),
                };
                let fc = match (iv.from_fc_s, iv.to_fc_s) {
                    (Some(a), Some(b)) if speedup_shown => format!("  (FC {a:.1} .. {b:.1} s)"),
                    _ => String::new(),
                };
                let _ = writeln!(
                    o,
                    "  {:>8.1} .. {:>8.1} s  fix {} {:<9} {}{fc}",
                    iv.from_s, iv.to_s, iv.fix_type, iv.fix_name, sats
                );
            }
        }
        let b = &self.bad;
        let _ = writeln!(o, "\nbad frames");
        let _ = writeln!(
            o,
            "  bad CRC {}, decode errors {}, skipped bytes {} in {} resyncs, bad times {}, time jumps {}",
            b.bad_crc, b.decode_errors, b.skipped_bytes, b.resyncs, b.bad_time, b.time_jumps
        );
        if !b.decode_errors_by_type.is_empty() {
            let types: Vec<String> = b
                .decode_errors_by_type
                .iter()
                .map(|(k, n)| format!("{k}×{n}"))
                .collect();
            let _ = writeln!(o, "  undecodable: {}", types.join(", "));
        }
        if !b.unknown_by_id.is_empty() {
            let ids: Vec<String> = b
                .unknown_by_id
                .iter()
                .map(|(id, n)| format!("{id}×{n}"))
                .collect();
            let more = if b.unknown_ids_unlisted > 0 {
                format!(
                    " … and {} more ids ({} records)",
                    b.unknown_ids_unlisted, b.unknown_records_unlisted
                )
            } else {
                String::new()
            };
            let _ = writeln!(o, "  unknown ids: {}{more}", ids.join(", "));
        }
        if let Some(t) = b.truncated_tail {
            let _ = writeln!(
                o,
                "  truncated last record at byte {} ({} bytes)",
                t.offset, t.len
            );
        }
        let e = &self.engine;
        let _ = writeln!(o, "\nengine");
        let inputs: Vec<String> = e.inputs.iter().map(|(k, n)| format!("{k} {n}")).collect();
        let _ = writeln!(o, "  inputs: {}", inputs.join(", "));
        let outputs: Vec<String> = e.outputs.iter().map(|(k, n)| format!("{k} {n}")).collect();
        let _ = writeln!(o, "  outputs: {}", outputs.join(", "));
        let _ = writeln!(
            o,
            "  ignored: other systems {}, not for us {}, invalid {}, unused types {}",
            e.other_system,
            e.not_for_us,
            e.invalid,
            e.unused.values().sum::<u64>()
        );
        if let Some(m) = &self.model {
            let imu = match (&m.imu_source, m.imu_rate_hz) {
                (Some(src), Some(r)) => format!("{src} at {r:.2} Hz"),
                (Some(src), None) => src.clone(),
                _ => "no IMU".to_string(),
            };
            let _ = writeln!(
                o,
                "\nmodel       {} samples at {:.0} Hz, step {} ({imu})",
                m.window_len, m.rate_hz, m.stride
            );
            let _ = writeln!(
                o,
                "  IMU samples {}, windows {}, inferences {}, failed {}, unlike the training \
                 inputs {}",
                m.samples_in, m.windows, m.inferences, m.failed, m.unlike_training
            );
            let _ = writeln!(
                o,
                "  window restarts: gaps {}, time reversals {}; samples dropped {}",
                m.gaps, m.time_reversals, m.dropped_samples
            );
        }
        for w in &self.warnings {
            let _ = writeln!(o, "WARNING     {w}");
        }
        for f in &self.csv_files {
            let _ = writeln!(o, "csv         {f}");
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_lines_are_json_objects_with_typed_fields() {
        use crate::engine::event::Event;
        use crate::engine::types::{DaemonState, VisionEstimate};
        let line = output_jsonl(
            5,
            &Output::Event(Event::TrajectoryRefused {
                reason: "a \"quoted\" word".into(),
            }),
        );
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["t_us"], 5);
        assert_eq!(v["output"], "Event");
        assert_eq!(v["value"]["event"], "trajectory_refused");
        assert_eq!(v["value"]["reason"], "a \"quoted\" word");
        let vpe = VisionEstimate {
            usec: 7,
            pos_ned_m: [1.5, -2.25, 0.1],
            rpy_rad: [0.0; 3],
            covariance: [0.0; 21],
            reset_counter: 3,
        };
        let v: serde_json::Value =
            serde_json::from_str(&output_jsonl(9, &Output::Vision(vpe))).unwrap();
        assert_eq!(v["output"], "Vision");
        assert_eq!(v["value"]["pos_ned_m"][1], -2.25);
        assert_eq!(v["value"]["reset_counter"], 3);
        // f32 written in its shortest form: 0.1, not 0.10000000149011612
        assert!(output_jsonl(9, &Output::Vision(vpe)).contains("[1.5,-2.25,0.1]"));
        let hb = output_jsonl(1, &Output::Heartbeat(DaemonState::Standby));
        assert_eq!(hb, r#"{"t_us":1,"output":"Heartbeat","value":"Standby"}"#);
    }
}
