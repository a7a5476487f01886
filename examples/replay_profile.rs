//! Where a tlog replay through the engine spends its time: the same file at five levels,
//! interleaved rounds, thread CPU time (the machine may be shared), medians:
//!
//! * `frames`: the bare tlog reader (records, framing, CRC);
//! * `decode`: the same plus every frame decoded into a `MavMessage`;
//! * `summary`: `app::replay::Replayer` with no vehicle (the summary only, no engine);
//! * `engine`: `replay_file` through the engine without a model;
//! * `engine+model`: `replay_file` with the model (as `quadposnet replay` and
//!   `benches/replay.rs` run it), with the time spent inside the model's `predict` (and the
//!   number of windows) measured by a wrapper around the regressor.
//!
//! ```sh
//! cargo run --release --example replay_profile -- FILE.tlog [MODEL.onnx] [ROUNDS]
//! ```
//!
//! The differences between levels split the per-record cost: `summary − decode` is the replay
//! summary's bookkeeping, `engine − summary` the engine's per-record work, `engine+model −
//! engine` the model (compare with the measured time in `predict`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use quadposnet::app::replay::{replay_file, ReplayOptions, Replayer};
use quadposnet::config::Config;
use quadposnet::engine::regressor::{
    ImuWindow, OutputFrame, Prediction, Regressor, RegressorError, WindowSpec,
};
use quadposnet::engine::Engine;
use quadposnet::io::tlog::{TlogEvent, TlogReader};
use quadposnet::nn::TractRegressor;

#[path = "../benches/support/cpu.rs"]
#[allow(dead_code)]
mod cpu;
use cpu::thread_cpu_ns;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// A regressor that times the one it wraps (thread CPU time inside `predict`).
struct Timed {
    inner: TractRegressor,
    calls: Arc<(AtomicU64, AtomicU64)>,
}

impl Regressor for Timed {
    fn spec(&self) -> WindowSpec {
        self.inner.spec()
    }
    fn output_frame(&self) -> OutputFrame {
        self.inner.output_frame()
    }
    fn predict(&mut self, window: &ImuWindow) -> Result<Prediction, RegressorError> {
        let c0 = thread_cpu_ns();
        let r = self.inner.predict(window);
        self.calls.0.fetch_add(1, Ordering::Relaxed);
        self.calls
            .1
            .fetch_add(thread_cpu_ns() - c0, Ordering::Relaxed);
        r
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = PathBuf::from(
        args.first()
            .expect("usage: replay_profile FILE.tlog [MODEL] [ROUNDS]"),
    );
    let model = args
        .get(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("models/d3-mh-s0.onnx"));
    let rounds: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(7);
    let cfg = Config::default();
    let opts = ReplayOptions::default();
    let records = TlogReader::open(&path)
        .expect("open tlog")
        .filter(|e| e.is_ok())
        .count();

    let mut t: [Vec<f64>; 5] = Default::default();
    let mut model_ms = Vec::new();
    let mut windows = 0u64;
    let mut outputs = 0usize;
    for _ in 0..rounds {
        let c0 = thread_cpu_ns();
        let n = TlogReader::open(&path)
            .unwrap()
            .filter(|e| e.is_ok())
            .count();
        t[0].push((thread_cpu_ns() - c0) as f64 * 1e-6);
        assert_eq!(n, records);

        let c0 = thread_cpu_ns();
        let mut decoded = 0usize;
        for ev in TlogReader::open(&path).unwrap() {
            if let Ok(TlogEvent::Record(r)) = ev {
                decoded += r.frame.decode().is_ok() as usize;
            }
        }
        t[1].push((thread_cpu_ns() - c0) as f64 * 1e-6);
        std::hint::black_box(decoded);

        let e = Engine::new(cfg.engine_config(), None);
        let c0 = thread_cpu_ns();
        let mut rp = Replayer::new(e, None, &opts).unwrap();
        let mut reader = TlogReader::open(&path).unwrap();
        for ev in reader.by_ref() {
            rp.feed(&ev.unwrap(), &mut |_, _| {}).unwrap();
        }
        std::hint::black_box(rp.finish(reader.stats()).unwrap());
        t[2].push((thread_cpu_ns() - c0) as f64 * 1e-6);

        let e = Engine::new(cfg.engine_config(), None);
        let c0 = thread_cpu_ns();
        std::hint::black_box(replay_file(&path, &opts, e, &mut |_, _| {}).unwrap());
        t[3].push((thread_cpu_ns() - c0) as f64 * 1e-6);

        let calls = Arc::new((AtomicU64::new(0), AtomicU64::new(0)));
        let reg = Timed {
            inner: TractRegressor::load(&model).expect("load model"),
            calls: calls.clone(),
        };
        let e = Engine::new(cfg.engine_config(), Some(Box::new(reg)));
        let c0 = thread_cpu_ns();
        outputs = 0;
        std::hint::black_box(
            replay_file(&path, &opts, e, &mut |_, o| {
                outputs += 1;
                std::hint::black_box(o);
            })
            .unwrap(),
        );
        t[4].push((thread_cpu_ns() - c0) as f64 * 1e-6);
        let (n, ns) = (
            calls.0.load(Ordering::Relaxed),
            calls.1.load(Ordering::Relaxed),
        );
        windows = n;
        model_ms.push(ns as f64 * 1e-6);
    }
    let names = ["frames", "decode", "summary", "engine", "engine+model"];
    println!(
        "{}: {records} records, {windows} windows, {outputs} outputs, {rounds} rounds (thread CPU, medians)",
        path.display()
    );
    let med: Vec<f64> = t.iter().map(|v| median(v.clone())).collect();
    for (k, name) in names.iter().enumerate() {
        let delta = if k > 0 { med[k] - med[k - 1] } else { med[k] };
        println!(
            "  {name:<13} {:>9.2} ms  {:>7.3} µs/record  (+{:>8.2} ms over the level above)",
            med[k],
            med[k] * 1e3 / records as f64,
            delta
        );
    }
    let m = median(model_ms);
    println!(
        "  in predict    {m:>9.2} ms  {:>7.1} µs/window  ({:.0} % of engine+model)",
        m * 1e3 / windows.max(1) as f64,
        100.0 * m / med[4]
    );
}
