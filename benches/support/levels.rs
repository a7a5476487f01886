//! The measured work of the replay benchmark, shared by `benches/replay.rs` (criterion) and
//! `examples/bench_worker.rs` (the paired runs of
//! `scripts/bench.sh`), so every harness times the same code.

use std::path::Path;

use quadposnet::app::replay::{replay_file, ReplayOptions};
use quadposnet::config::Config;
use quadposnet::engine::Engine;
use quadposnet::io::tlog::{TlogEvent, TlogReader};
use quadposnet::nn::TractRegressor;

/// The bare tlog reader (records, framing, CRC): good records.
pub fn frames(path: &Path) -> usize {
    TlogReader::open(path)
        .map(|r| r.filter(|e| e.is_ok()).count())
        .unwrap_or(0)
}

/// The tlog reader plus every frame decoded into a `MavMessage` (what pymavlink does for
/// every message): frames decoded.
pub fn decode(path: &Path) -> usize {
    let Ok(reader) = TlogReader::open(path) else {
        return 0;
    };
    let mut decoded = 0usize;
    for ev in reader {
        if let Ok(TlogEvent::Record(r)) = ev {
            decoded += r.frame.decode().is_ok() as usize;
        }
    }
    decoded
}

/// An engine with the model, as `quadposnet replay` builds it (outside the timed part).
pub fn engine(model: &Path) -> Engine {
    let reg = TractRegressor::load(model).expect("load the bench model");
    Engine::new(Config::default().engine_config(), Some(Box::new(reg)))
}

/// One replay of `path` through `engine` (as `quadposnet replay` runs it): engine outputs.
pub fn replay(path: &Path, engine: &mut Engine) -> usize {
    let mut outputs = 0usize;
    let s = replay_file(path, &ReplayOptions::default(), engine, &mut |_, o| {
        outputs += 1;
        std::hint::black_box(o);
    })
    .expect("replay");
    std::hint::black_box(s);
    outputs
}
