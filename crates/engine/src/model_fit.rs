//! Does the loaded model fit the IMU stream it is fed? Its training IMU and rate (from the
//! sidecar) against the stream the autopilot sends, said once per run in live mode and replay.
//!
//! A model trained on another IMU (a DJI or Crazyflie data set's, or RAW_IMU when the stream
//! is HIGHRES_IMU) sees other biases, noise and filtering than it learned; one trained at a
//! higher rate than the stream delivers is fed interpolated windows. Neither stops the daemon
//! — a trial may mean it — but both are the first suspects when dead reckoning drifts, so the
//! operator is told which, with the numbers, before any outage.

use super::types::{ImuSample, ImuSource};

/// What the model was trained on (from its sidecar).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedOn {
    /// The IMU name the sidecar records: an autopilot message (`RAW_IMU`, `HIGHRES_IMU`,
    /// `SCALED_IMU2`, …) or a data set's sensor (`IMU_1`, …).
    pub imu: String,
    /// The data set (`tlog`, `d3`, `cf`, …).
    pub dataset: String,
    /// The model's sample rate, Hz.
    pub rate_hz: f64,
}

/// A stream this much slower than the model is reported (windows are interpolated).
pub const SLOW_STREAM_RATIO: f64 = 0.8;
/// The stream rate is measured over this much sensor time, µs.
const RATE_SPAN_US: u64 = 2_000_000;

/// One way the stream does not fit the model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Misfit {
    /// Trained on a data set's IMU, not on an autopilot's stream.
    ForeignImu {
        /// The sidecar's IMU name.
        trained: String,
        /// Its data set.
        dataset: String,
        /// The stream.
        stream: String,
    },
    /// Trained on another autopilot IMU message than the stream.
    OtherMessage {
        /// The sidecar's IMU name.
        trained: String,
        /// The stream.
        stream: String,
    },
    /// The stream is slower than the model's rate.
    SlowStream {
        /// Measured stream rate, Hz.
        stream_hz: f64,
        /// The model's rate, Hz.
        model_hz: f64,
    },
}

impl std::fmt::Display for Misfit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Misfit::ForeignImu {
                trained,
                dataset,
                stream,
            } => write!(
                f,
                "the model was trained on data set {dataset}'s {trained}, not on an autopilot \
                 IMU stream ({stream} here): expect drift; train on this vehicle \
                 (docs/train-your-vehicle.md)"
            ),
            Misfit::OtherMessage { trained, stream } => write!(
                f,
                "the model was trained on {trained}, the stream is {stream}: other filtering \
                 and units path; expect more drift"
            ),
            Misfit::SlowStream {
                stream_hz,
                model_hz,
            } => write!(
                f,
                "the IMU stream runs at {stream_hz:.1} Hz, below the model's {model_hz:.0} Hz: \
                 its windows are interpolated (raise the stream rate, [rates] imu_hz)"
            ),
        }
    }
}

impl Misfit {
    /// Under 50 bytes, for a STATUSTEXT.
    pub fn short(&self) -> String {
        match self {
            Misfit::ForeignImu { dataset, .. } => {
                format!("QPN: model from {dataset}, not this IMU")
            }
            Misfit::OtherMessage { trained, stream } => {
                format!("QPN: model {trained}, stream {stream}")
            }
            Misfit::SlowStream {
                stream_hz,
                model_hz,
            } => format!("QPN: IMU {stream_hz:.0} Hz < model {model_hz:.0} Hz"),
        }
    }
}

/// The autopilot message an IMU name stands for, if it is one.
pub fn autopilot_source(name: &str) -> Option<ImuSource> {
    Some(match name.trim().to_ascii_uppercase().as_str() {
        "RAW_IMU" => ImuSource::RawImu,
        "HIGHRES_IMU" => ImuSource::HighresImu,
        "SCALED_IMU" => ImuSource::ScaledImu(1),
        "SCALED_IMU2" => ImuSource::ScaledImu(2),
        "SCALED_IMU3" => ImuSource::ScaledImu(3),
        _ => return None,
    })
}

/// The message name of a stream.
pub fn source_name(s: ImuSource) -> String {
    match s {
        ImuSource::RawImu => "RAW_IMU".into(),
        ImuSource::HighresImu => "HIGHRES_IMU".into(),
        ImuSource::ScaledImu(1) => "SCALED_IMU".into(),
        ImuSource::ScaledImu(n) => format!("SCALED_IMU{n}"),
    }
}

/// Watches the stream once against the model.
#[derive(Debug, Clone)]
pub struct ModelFit {
    trained: TrainedOn,
    source_checked: bool,
    rate_checked: bool,
    /// (source, first sensor time, samples) of the stream being measured.
    span: Option<(ImuSource, u64, u64)>,
}

impl ModelFit {
    /// A watcher for a model trained on `trained`.
    pub fn new(trained: TrainedOn) -> Self {
        Self {
            trained,
            source_checked: false,
            rate_checked: false,
            span: None,
        }
    }

    /// One sample of the stream; a misfit found now (each kind is said once per run).
    pub fn on_imu(&mut self, s: &ImuSample) -> Option<Misfit> {
        if !self.source_checked {
            self.source_checked = true;
            let stream = source_name(s.source);
            match autopilot_source(&self.trained.imu) {
                None => {
                    return Some(Misfit::ForeignImu {
                        trained: self.trained.imu.clone(),
                        dataset: self.trained.dataset.clone(),
                        stream,
                    })
                }
                Some(src) if src != s.source => {
                    return Some(Misfit::OtherMessage {
                        trained: self.trained.imu.clone(),
                        stream,
                    })
                }
                Some(_) => {}
            }
        }
        if self.rate_checked {
            return None;
        }
        let (src, t0, n) = match self.span {
            // a new stream (fallback, reboot, time going back): measure it afresh
            Some((src, t0, n)) if src == s.source && s.sensor_t_us >= t0 => (src, t0, n + 1),
            _ => (s.source, s.sensor_t_us, 0),
        };
        self.span = Some((src, t0, n));
        let span_us = s.sensor_t_us - t0;
        if span_us < RATE_SPAN_US {
            return None;
        }
        self.rate_checked = true;
        let stream_hz = n as f64 * 1e6 / span_us as f64;
        (stream_hz < SLOW_STREAM_RATIO * self.trained.rate_hz).then_some(Misfit::SlowStream {
            stream_hz,
            model_hz: self.trained.rate_hz,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_us: u64, source: ImuSource) -> ImuSample {
        ImuSample {
            sensor_t_us: t_us,
            acc_frd_mps2: [0.0, 0.0, -9.81],
            gyro_frd_rps: [0.0; 3],
            source,
        }
    }

    fn run(trained: &str, dataset: &str, model_hz: f64, src: ImuSource, hz: f64) -> Vec<Misfit> {
        let mut f = ModelFit::new(TrainedOn {
            imu: trained.into(),
            dataset: dataset.into(),
            rate_hz: model_hz,
        });
        let dt = (1e6 / hz) as u64;
        (0..(5.0 * hz) as u64)
            .filter_map(|k| f.on_imu(&sample(1_000_000 + k * dt, src)))
            .collect()
    }

    #[test]
    fn a_model_trained_on_the_stream_it_gets_is_quiet() {
        assert!(run("RAW_IMU", "tlog", 100.0, ImuSource::RawImu, 200.0).is_empty());
        assert!(run("RAW_IMU", "tlog", 100.0, ImuSource::RawImu, 90.0).is_empty());
    }

    #[test]
    fn another_imu_a_data_set_imu_and_a_slow_stream_are_each_said_once() {
        let m = run("RAW_IMU", "tlog", 100.0, ImuSource::HighresImu, 200.0);
        assert_eq!(m.len(), 1, "{m:?}");
        assert!(matches!(&m[0], Misfit::OtherMessage { stream, .. } if stream == "HIGHRES_IMU"));
        let m = run("IMU_1", "d3", 120.0, ImuSource::RawImu, 200.0);
        assert!(matches!(&m[..], [Misfit::ForeignImu { dataset, .. }] if dataset == "d3"));
        // the 2018 real log: IMU at ~1 Hz under a 100 Hz model
        let m = run("RAW_IMU", "tlog", 100.0, ImuSource::RawImu, 1.0);
        match &m[..] {
            [Misfit::SlowStream { stream_hz, .. }] => assert!((stream_hz - 1.0).abs() < 0.01),
            other => panic!("{other:?}"),
        }
        for x in [
            &run("RAW_IMU", "tlog", 100.0, ImuSource::HighresImu, 10.0)[..],
            &m[..],
        ] {
            assert!(x.iter().all(|m| m.short().len() < 50), "{x:?}");
        }
    }
}
