//! Where tract spends a single-window inference: per-op-type time of the optimised plan of a
//! model, and the cost of the `TractRegressor` wrapper around it (normalisation, tensor
//! allocation, output copy) compared with running the bare plan on a prepared input.
//!
//! ```sh
//! cargo run --release --example tract_profile -- models/d3-mh-s0.onnx [ITERATIONS]
//! ```
//!
//! Prints medians over interleaved rounds (the machine is shared: compare within one run).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use quadposnet::nn::{ModelMeta, TractRegressor};
use tract_onnx::prelude::*;

fn median_us(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The fixed input of `benches/inference.rs` (SI units), channel-major 6 × len.
fn fixed_input(meta: &ModelMeta) -> Vec<f32> {
    let n = meta.window;
    let mut x = vec![0f32; 6 * n];
    for c in 0..6 {
        for k in 0..n {
            x[c * n + k] = meta.norm_mean[c] + meta.norm_std[c] * (0.37 * k as f32 + c as f32).sin();
        }
    }
    x
}

fn main() -> TractResult<()> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().unwrap_or_else(|| "models/d3-mh-s0.onnx".into()));
    let iters_n: usize = args.next().map(|s| s.parse().unwrap()).unwrap_or(2000);
    let meta = ModelMeta::load_for(&path).map_err(|e| TractError::msg(e.to_string()))?;

    // the plan exactly as TractRegressor builds it: batch-1 input facts, optimised, runnable
    let mut model = tract_onnx::onnx().model_for_path(&path)?;
    for (k, spec) in meta.inputs.iter().enumerate() {
        model = model.with_input_fact(k, f32::fact(spec.shape.clone()).into())?;
    }
    let typed = model.into_optimized()?;
    println!("optimised graph: {} nodes", typed.nodes().len());
    for n in typed.nodes() {
        println!("  #{:<3} {:<28} {}", n.id, n.op().name(), n.name);
    }
    let plan = typed.into_runnable()?;
    let mut state = plan.spawn()?;

    let x = fixed_input(&meta);
    let len = meta.window;
    let idx = meta.input_channel_indices().map_err(|e| TractError::msg(e))?;
    let inputs: TVec<TValue> = meta
        .inputs
        .iter()
        .zip(&idx)
        .map(|(spec, ch)| {
            let mut v = Vec::new();
            for &c in ch {
                let (m, s) = (meta.norm_mean[c], meta.norm_std[c]);
                v.extend(x[c * len..(c + 1) * len].iter().map(|a| (a - m) / s));
            }
            Tensor::from_shape(&spec.shape, &v).unwrap().into()
        })
        .collect();

    // per-node time via the plan's eval hook
    let mut per_op: BTreeMap<String, Duration> = BTreeMap::new();
    let mut per_node: BTreeMap<usize, (String, Duration)> = BTreeMap::new();
    for _ in 0..200 {
        state.run(inputs.clone())?;
    }
    let t_prof = Instant::now();
    for _ in 0..iters_n {
        state.run_plan_with_eval(inputs.clone(), |ctx, st, node, input| {
            let t0 = Instant::now();
            let r = tract_onnx::tract_core::plan::eval(ctx, st, node, input);
            let dt = t0.elapsed();
            *per_op.entry(node.op().name().to_string()).or_default() += dt;
            per_node
                .entry(node.id)
                .or_insert_with(|| (format!("{} {}", node.op().name(), node.name), Duration::ZERO))
                .1 += dt;
            r
        })?;
    }
    let prof_total = t_prof.elapsed().as_secs_f64() * 1e6 / iters_n as f64;
    let accounted: f64 = per_op.values().map(|d| d.as_secs_f64()).sum::<f64>() * 1e6 / iters_n as f64;
    println!("\nper op type, µs per inference (profiled run {prof_total:.1} µs, of which in ops {accounted:.1} µs):");
    let mut ops: Vec<_> = per_op.iter().collect();
    ops.sort_by(|a, b| b.1.cmp(a.1));
    for (name, d) in ops {
        let us = d.as_secs_f64() * 1e6 / iters_n as f64;
        println!("  {name:<28} {us:7.2} µs  {:5.1} %", 100.0 * us / accounted);
    }
    println!("\nslowest nodes:");
    let mut nodes: Vec<_> = per_node.values().collect();
    nodes.sort_by(|a, b| b.1.cmp(&a.1));
    for (name, d) in nodes.into_iter().take(12) {
        println!("  {:7.2} µs  {name}", d.as_secs_f64() * 1e6 / iters_n as f64);
    }

    // wrapper overhead: interleave bare state.run on prepared inputs and the regressor
    let mut reg = TractRegressor::load(&path).map_err(|e| TractError::msg(e.to_string()))?;
    let (mut bare, mut wrapped) = (Vec::new(), Vec::new());
    for _round in 0..15 {
        let t0 = Instant::now();
        for _ in 0..iters_n / 10 {
            std::hint::black_box(state.run(inputs.clone())?);
        }
        bare.push(t0.elapsed().as_secs_f64() * 1e6 / (iters_n / 10) as f64);
        let t0 = Instant::now();
        for _ in 0..iters_n / 10 {
            std::hint::black_box(reg.run_raw(&x).unwrap());
        }
        wrapped.push(t0.elapsed().as_secs_f64() * 1e6 / (iters_n / 10) as f64);
    }
    let (b, w) = (median_us(bare), median_us(wrapped));
    println!(
        "\nbare plan {b:.1} µs, TractRegressor::run_raw {w:.1} µs (wrapper {:.1} µs, {:.1} %), medians of 15 interleaved rounds",
        w - b,
        100.0 * (w - b) / b
    );
    Ok(())
}
