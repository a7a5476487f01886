//! Our side of the paired benchmarks of `scripts/bench.sh`: a long-lived process that runs one
//! measured batch per command, so `scripts/bench_paired.py` can alternate it batch by batch with
//! the baseline (onnxruntime, pymavlink) running in its own long-lived process. On a shared VM
//! the speed of a core drifts by 2× over minutes; only batches measured seconds apart compare.
//!
//! Commands on stdin, one per line; one JSON object per line on stdout:
//!
//! * `infer MODEL.onnx ITERS` → `{"wall_ns", "cpu_ns", "iters", "out"}`: ITERS calls of
//!   `TractRegressor::run_raw` on the model's probe window (`ModelMeta::probe_window`), the
//!   call the daemon makes per window; the model is loaded and warmed up on first use;
//! * `replay TLOG MODEL.onnx` → `{"wall_ns", "cpu_ns", "outputs"}`: one `replay_file` through
//!   a fresh engine with the model (built outside the timed part), as `quadposnet replay`;
//! * `decode TLOG` / `frames TLOG` → `{"wall_ns", "cpu_ns", "records"}`: the tlog reader with
//!   every frame decoded into a `MavMessage` / the bare reader (framing, CRC);
//! * `quit`.
//!
//! Times: wall (`Instant`) and this thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`). A bad
//! command gets `{"error": …}`.

use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use quadposnet::nn::TractRegressor;

#[path = "../benches/support/cpu.rs"]
#[allow(dead_code)]
mod cpu;
use cpu::thread_cpu_ns;
#[path = "../benches/support/levels.rs"]
mod levels;

/// Wall and CPU ns of `f`, and its result.
fn timed<T>(f: impl FnOnce() -> T) -> (u128, u64, T) {
    let (t0, c0) = (Instant::now(), thread_cpu_ns());
    let v = f();
    (t0.elapsed().as_nanos(), thread_cpu_ns() - c0, v)
}

struct Worker {
    models: HashMap<PathBuf, (TractRegressor, Vec<f32>)>,
}

impl Worker {
    fn infer(&mut self, model: &Path, iters: u64) -> Result<String, String> {
        if !self.models.contains_key(model) {
            let mut reg = TractRegressor::load(model).map_err(|e| e.to_string())?;
            let x = reg.meta().probe_window();
            for _ in 0..50 {
                reg.run_raw(&x).map_err(|e| e.to_string())?;
            }
            self.models.insert(model.to_path_buf(), (reg, x));
        }
        let (reg, x) = self.models.get_mut(model).ok_or("model not loaded")?;
        let (wall, cpu, out) = timed(|| {
            let mut last = Ok(Vec::new());
            for _ in 0..iters {
                last = std::hint::black_box(reg.run_raw(std::hint::black_box(x)));
                if last.is_err() {
                    break;
                }
            }
            last
        });
        let out = out.map_err(|e| e.to_string())?;
        Ok(format!(
            "{{\"wall_ns\": {wall}, \"cpu_ns\": {cpu}, \"iters\": {iters}, \"out\": {out:?}}}"
        ))
    }

    fn command(&mut self, line: &str) -> Result<String, String> {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["infer", model, iters] => {
                let iters = iters.parse().map_err(|_| format!("bad ITERS {iters:?}"))?;
                self.infer(Path::new(model), iters)
            }
            ["replay", tlog, model] => {
                let engine = levels::engine(Path::new(model));
                let (wall, cpu, n) = timed(|| levels::replay(Path::new(tlog), engine));
                Ok(format!(
                    "{{\"wall_ns\": {wall}, \"cpu_ns\": {cpu}, \"outputs\": {n}}}"
                ))
            }
            ["decode", tlog] | ["frames", tlog] => {
                let p = Path::new(tlog);
                let (wall, cpu, n) = if w[0] == "decode" {
                    timed(|| levels::decode(p))
                } else {
                    timed(|| levels::frames(p))
                };
                Ok(format!(
                    "{{\"wall_ns\": {wall}, \"cpu_ns\": {cpu}, \"records\": {n}}}"
                ))
            }
            _ => Err(format!("unknown command {line:?}")),
        }
    }
}

fn main() {
    let mut worker = Worker {
        models: HashMap::new(),
    };
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let Ok(line) = line else { break };
        let line = line.trim();
        if line == "quit" {
            break;
        }
        if line.is_empty() {
            continue;
        }
        let reply = worker
            .command(line)
            .unwrap_or_else(|e| format!("{{\"error\": {e:?}}}"));
        if writeln!(stdout, "{reply}")
            .and_then(|_| stdout.flush())
            .is_err()
        {
            break;
        }
    }
}
