//! Where tract spends a single-window inference: per-op-type time of the optimised plan of a
//! model as exported and after `nn::tract::fuse_leaky_relu` (both planned under
//! `nn::tract::PLAN_KNOBS`, as the daemon plans them; run with `TRACT_LAZY_IM2COL_MIN_KERNEL`
//! unset vs the daemon to see tract's default codegen), and both against the daemon's
//! `TractRegressor` (normalisation into its input tensors, output copy around the fused plan).
//!
//! ```sh
//! cargo run --release --example tract_profile -- models/d3-mh-s0.onnx [ITERATIONS]   # VERBOSE=1: graphs
//! ```
//!
//! Prints medians over interleaved rounds (the machine is shared: compare within one run).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use quadposnet::nn::tract::{fuse_leaky_relu, plan_inputs, PLAN_KNOBS};
use quadposnet::nn::{ModelMeta, TractRegressor};
use tract_onnx::prelude::*;
use tract_onnx::tract_core::knobs::KnobScope;

#[path = "../benches/support/cpu.rs"]
#[allow(dead_code)]
mod cpu;
use cpu::thread_cpu_ns;

fn median_us(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Per-op-type and per-node time of one plan, via the plan's eval hook.
fn profile(
    label: &str,
    state: &mut TypedSimpleState,
    inputs: &TVec<TValue>,
    iters_n: usize,
) -> TractResult<()> {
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
                .or_insert_with(|| {
                    (
                        format!("{} {}", node.op().name(), node.name),
                        Duration::ZERO,
                    )
                })
                .1 += dt;
            r
        })?;
    }
    let total = t_prof.elapsed().as_secs_f64() * 1e6 / iters_n as f64;
    let in_ops: f64 = per_op.values().map(|d| d.as_secs_f64()).sum::<f64>() * 1e6 / iters_n as f64;
    println!("\n{label}: per op type, µs per inference (profiled run {total:.1} µs, in ops {in_ops:.1} µs):");
    let mut ops: Vec<_> = per_op.iter().collect();
    ops.sort_by(|a, b| b.1.cmp(a.1));
    for (name, d) in ops {
        let us = d.as_secs_f64() * 1e6 / iters_n as f64;
        println!("  {name:<28} {us:7.2} µs  {:5.1} %", 100.0 * us / in_ops);
    }
    println!("{label}: slowest nodes:");
    let mut nodes: Vec<_> = per_node.values().collect();
    nodes.sort_by_key(|n| std::cmp::Reverse(n.1));
    for (name, d) in nodes.into_iter().take(8) {
        println!(
            "  {:7.2} µs  {name}",
            d.as_secs_f64() * 1e6 / iters_n as f64
        );
    }
    Ok(())
}

fn main() -> TractResult<()> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().unwrap_or_else(|| "models/d3-mh-s0.onnx".into()));
    let iters_n: usize = args.next().map(|s| s.parse().unwrap()).unwrap_or(2000);
    let verbose = std::env::var_os("VERBOSE").is_some();
    let meta = ModelMeta::load_for(&path).map_err(|e| TractError::msg(e.to_string()))?;

    // the ONNX graph as exported
    let proto = tract_onnx::onnx().proto_model_for_path(&path)?;
    if let Some(g) = proto.graph.as_ref() {
        println!("ONNX graph: {} nodes", g.node.len());
        if verbose {
            for n in &g.node {
                println!("  {:<12} {:?} -> {:?}", n.op_type, n.input, n.output);
            }
        }
    }
    let mut fused_proto = proto.clone();
    let fused_n = fuse_leaky_relu(&mut fused_proto);
    println!("fuse_leaky_relu: {fused_n} activations rewritten to LeakyRelu");

    // the plans exactly as TractRegressor builds them: batch-1 input facts, optimised under
    // its tract knobs (lazy im2col), runnable
    let knobs = KnobScope::new(PLAN_KNOBS.iter().copied())?;
    let build = |proto: &tract_onnx::pb::ModelProto| -> TractResult<_> {
        let mut model = tract_onnx::onnx().model_for_proto_model(proto)?;
        for (k, spec) in meta.inputs.iter().enumerate() {
            model = model.with_input_fact(k, f32::fact(spec.shape.clone()).into())?;
        }
        let typed = knobs.enter(|| model.into_optimized())?;
        Ok((typed.nodes().len(), typed.into_runnable()?))
    };
    let (n_exported, plan_exported) = build(&proto)?;
    let (n_fused, plan_fused) = build(&fused_proto)?;
    println!("optimised plan: {n_exported} nodes as exported, {n_fused} with LeakyRelu");
    if verbose {
        for n in plan_fused.model().nodes() {
            println!("  #{:<3} {:<28} {}", n.id, n.op().name(), n.name);
        }
    }
    let mut state = plan_exported.spawn()?;
    let mut state_fused = plan_fused.spawn()?;

    let x = meta.probe_window();
    let inputs = plan_inputs(&meta, &x)?;

    for (label, st) in [
        ("as exported", &mut state),
        ("with LeakyRelu", &mut state_fused),
    ] {
        profile(label, st, &inputs, iters_n)?;
    }

    // interleaved timing: exported plan, fused plan, and the daemon's TractRegressor (fused)
    let mut reg = TractRegressor::load(&path).map_err(|e| TractError::msg(e.to_string()))?;
    let (y0, y1) = (state.run(inputs.clone())?, state_fused.run(inputs.clone())?);
    let (a, b) = (
        y0[0]
            .to_plain_array_view::<f32>()?
            .iter()
            .copied()
            .collect::<Vec<_>>(),
        y1[0]
            .to_plain_array_view::<f32>()?
            .iter()
            .copied()
            .collect::<Vec<_>>(),
    );
    let max_diff = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - q).abs())
        .fold(0f32, f32::max);
    let (mut t_exp, mut t_fused, mut t_reg) = (Vec::new(), Vec::new(), Vec::new());
    let (mut c_exp, mut c_fused, mut c_reg) = (Vec::new(), Vec::new(), Vec::new());
    let batch = (iters_n / 10).max(1);
    for _round in 0..15 {
        for (st, tw, tc) in [
            (&mut state, &mut t_exp, &mut c_exp),
            (&mut state_fused, &mut t_fused, &mut c_fused),
        ] {
            let (t0, c0) = (Instant::now(), thread_cpu_ns());
            for _ in 0..batch {
                std::hint::black_box(st.run(inputs.clone())?);
            }
            tw.push(t0.elapsed().as_secs_f64() * 1e6 / batch as f64);
            tc.push((thread_cpu_ns() - c0) as f64 * 1e-3 / batch as f64);
        }
        let (t0, c0) = (Instant::now(), thread_cpu_ns());
        for _ in 0..batch {
            std::hint::black_box(reg.run_raw(&x).unwrap());
        }
        t_reg.push(t0.elapsed().as_secs_f64() * 1e6 / batch as f64);
        c_reg.push((thread_cpu_ns() - c0) as f64 * 1e-3 / batch as f64);
    }
    println!(
        "\nmedians of 15 interleaved rounds of {batch} runs (wall / thread CPU, µs per window):"
    );
    println!(
        "  plan as exported       {:7.1} / {:7.1}",
        median_us(t_exp.clone()),
        median_us(c_exp.clone())
    );
    println!(
        "  plan with LeakyRelu    {:7.1} / {:7.1}",
        median_us(t_fused.clone()),
        median_us(c_fused.clone())
    );
    println!("  TractRegressor::run_raw {:6.1} / {:7.1}  (LeakyRelu plan + normalisation, tensors, output copy)", median_us(t_reg), median_us(c_reg));
    println!(
        "  LeakyRelu / exported: {:.2}x wall, {:.2}x CPU; outputs differ by at most {max_diff:.1e}",
        median_us(t_fused) / median_us(t_exp),
        median_us(c_fused) / median_us(c_exp)
    );
    Ok(())
}
