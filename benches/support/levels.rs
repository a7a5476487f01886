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
    open(path).filter(|e| e.is_ok()).count()
}

/// The tlog reader on `path`; a missing file ends the benchmark (a 0-record level would read
/// as infinitely fast).
fn open(path: &Path) -> TlogReader<std::io::BufReader<std::fs::File>> {
    TlogReader::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The tlog reader plus every frame decoded into a `MavMessage` (what pymavlink does for
/// every message): frames decoded.
pub fn decode(path: &Path) -> usize {
    let mut decoded = 0usize;
    for ev in open(path) {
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
pub fn replay(path: &Path, engine: Engine) -> usize {
    let mut outputs = 0usize;
    let s = replay_file(path, &ReplayOptions::default(), engine, &mut |_, o| {
        outputs += 1;
        std::hint::black_box(o);
    })
    .expect("replay");
    std::hint::black_box(s);
    outputs
}
