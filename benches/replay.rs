//! Tlog replay throughput (records/s): the bundled fixtures `tests/data/*.tlog` and, when
//! present, the shared ArduPilot SITL tlogs (`$QUADPOSNET_SHARED/data` or `../shared/data`,
//! `mavlink-logs/ardupilot-sitl/`). Three levels per file:
//!
//! * `tlog_frames/<log>`: the bare tlog decoder (`io::tlog::TlogReader`: records, framing, CRC);
//! * `tlog_decode/<log>`: the same plus every known frame decoded into a `MavMessage` (what
//!   pymavlink does for every message — the like-for-like comparison);
//! * `replay_engine/<log>`: `app::replay::replay_file` through the real engine with a
//!   committed model (`models/d3-mh-s0.onnx`, or `$QUADPOSNET_BENCH_MODEL`), as
//!   `quadposnet replay` runs it (engine built outside the timed part).
//!
//! Criterion gets wall time; thread CPU time per iteration is recorded beside it (the machine
//! may be shared: CPU time leaves out waiting for a core) in `target/bench-replay/cpu.json`.
//! Writes `target/bench-replay/files.json` (per log: path, bytes, records) so
//! `scripts/bench.sh` can turn criterion's medians into records/s and ratios against
//! pymavlink (`scripts/bench_pymavlink.py parse`) on the same files.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[path = "support/cpu.rs"]
mod cpu;
use cpu::{thread_cpu_ns, Samples};
#[path = "support/levels.rs"]
mod levels;

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode, Throughput};
use quadposnet::engine::Engine;
use quadposnet::io::tlog::TlogReader;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every tlog to replay: fixtures first, then the shared SITL logs.
pub fn tlogs() -> Vec<PathBuf> {
    let mut out = Vec::new();
    let shared = std::env::var_os("QUADPOSNET_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared"))
        .join("data/mavlink-logs/ardupilot-sitl");
    for dir in [root().join("tests/data"), shared] {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "tlog"))
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        out.extend(v);
    }
    out
}

fn count_records(path: &Path) -> u64 {
    TlogReader::open(path)
        .expect("open tlog")
        .filter(|e| e.is_ok())
        .count() as u64
}

fn model_path() -> PathBuf {
    std::env::var_os("QUADPOSNET_BENCH_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("models/d3-mh-s0.onnx"))
}

/// One measured replay level: `run(path)` once per iteration, wall to criterion, CPU beside it.
fn level(
    c: &mut Criterion,
    group: &str,
    name: &str,
    records: u64,
    cpu: &mut Vec<String>,
    mut run: impl FnMut() -> usize,
) {
    let mut samples = Samples::default();
    let mut g = c.benchmark_group(group);
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .throughput(Throughput::Elements(records));
    g.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let (t0, c0) = (Instant::now(), thread_cpu_ns());
            for _ in 0..iters {
                black_box(run());
            }
            let (wall, cpu_ns) = (t0.elapsed(), thread_cpu_ns() - c0);
            samples.push(iters, wall, cpu_ns);
            wall
        })
    });
    g.finish();
    cpu.push(format!("  \"{group}/{name}\": {}", samples.json()));
}

fn bench(c: &mut Criterion) {
    let files = tlogs();
    let model = model_path();
    let mut meta = Vec::new();
    let mut cpu = Vec::new();
    for path in &files {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let records = count_records(path);
        meta.push(format!(
            "  \"{name}\": {{\"path\": \"{}\", \"bytes\": {bytes}, \"records\": {records}}}",
            path.display()
        ));
        level(c, "tlog_frames", &name, records, &mut cpu, || {
            levels::frames(path)
        });
        level(c, "tlog_decode", &name, records, &mut cpu, || {
            levels::decode(path)
        });
        // the engine (with its model) is built before each timed replay, as the CLI does
        let mut engine: Option<Engine> = None;
        let fresh = || levels::engine(&model);
        let mut samples = Samples::default();
        let mut g = c.benchmark_group("replay_engine");
        g.sampling_mode(SamplingMode::Flat)
            .sample_size(10)
            .throughput(Throughput::Elements(records));
        g.bench_function(&name, |b| {
            b.iter_custom(|iters| {
                let (mut wall, mut cpu_ns) = (Duration::ZERO, 0u64);
                for _ in 0..iters {
                    let e = engine.take().unwrap_or_else(fresh);
                    let (t0, c0) = (Instant::now(), thread_cpu_ns());
                    black_box(levels::replay(path, e));
                    wall += t0.elapsed();
                    cpu_ns += thread_cpu_ns() - c0;
                    engine = Some(fresh());
                }
                samples.push(iters, wall, cpu_ns);
                wall
            })
        });
        g.finish();
        cpu.push(format!("  \"replay_engine/{name}\": {}", samples.json()));
    }
    let out = root().join("target/bench-replay");
    let _ = std::fs::create_dir_all(&out);
    let _ = std::fs::write(
        out.join("files.json"),
        format!("{{\n{}\n}}\n", meta.join(",\n")),
    );
    let _ = std::fs::write(
        out.join("cpu.json"),
        format!("{{\n{}\n}}\n", cpu.join(",\n")),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
