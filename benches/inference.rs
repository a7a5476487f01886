//! Single-window inference latency of every committed seed-0 model under tract (batch 1,
//! plan built once, state reused), as the daemon runs it. `scripts/bench.sh` runs this and
//! then the same ONNX files under onnxruntime, and prints the ratio.
//!
//! Besides criterion's own report, writes `target/bench-inference/tract.json` with, per model,
//! the output on a fixed input (so the onnxruntime side can check it computes the same thing),
//! and `target/bench-inference/tract_cpu.json` with the median wall and thread-CPU µs per call
//! (CPU time leaves out waiting for a core on a shared machine).

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use quadposnet::nn::TractRegressor;

#[path = "support/cpu.rs"]
mod cpu;
use cpu::{thread_cpu_ns, Samples};

fn bench(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().is_some_and(|x| x == "onnx")
                        && p.file_stem()
                            .is_some_and(|s| s.to_string_lossy().ends_with("-s0"))
                })
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    let mut outputs = Vec::new();
    let mut cpu_rows = Vec::new();
    for f in files {
        let name = f.file_stem().unwrap().to_string_lossy().to_string();
        let mut reg = match TractRegressor::load(&f) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("skipping {name}: {e}");
                continue;
            }
        };
        let x = reg.meta().probe_window();
        let y = reg.run_raw(&x).expect("tract run");
        outputs.push(format!("  \"{name}\": {y:?}"));
        // wall time to criterion; thread CPU time beside it (tract_cpu.json)
        let mut samples = Samples::default();
        c.bench_function(&format!("tract/{name}"), |b| {
            b.iter_custom(|iters| {
                let (t0, c0) = (std::time::Instant::now(), thread_cpu_ns());
                for _ in 0..iters {
                    black_box(reg.run_raw(black_box(&x)).expect("tract run"));
                }
                let (wall, cpu_ns) = (t0.elapsed(), thread_cpu_ns() - c0);
                samples.push(iters, wall, cpu_ns);
                wall
            })
        });
        cpu_rows.push(format!("  \"{name}\": {}", samples.json()));
    }
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-inference");
    let _ = std::fs::create_dir_all(&out);
    let _ = std::fs::write(
        out.join("tract.json"),
        format!("{{\n{}\n}}\n", outputs.join(",\n")),
    );
    let _ = std::fs::write(
        out.join("tract_cpu.json"),
        format!("{{\n{}\n}}\n", cpu_rows.join(",\n")),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(50)
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
