//! `nn::tract::fuse_leaky_relu` rewrites every exported LeakyReLU of a committed model and the
//! rewritten model computes the same outputs (functional check, no timing).

use std::path::Path;

use tract_onnx::prelude::*;

fn run(proto: &tract_onnx::pb::ModelProto, shapes: &[Vec<usize>]) -> Vec<f32> {
    let mut model = tract_onnx::onnx().model_for_proto_model(proto).unwrap();
    for (k, s) in shapes.iter().enumerate() {
        model = model
            .with_input_fact(k, f32::fact(s.clone()).into())
            .unwrap();
    }
    let plan = model.into_optimized().unwrap().into_runnable().unwrap();
    let inputs: TVec<TValue> = shapes
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let n: usize = s.iter().product();
            let v: Vec<f32> = (0..n).map(|i| (0.37 * i as f32 + k as f32).sin()).collect();
            Tensor::from_shape(s, &v).unwrap().into()
        })
        .collect();
    let out = plan.run(inputs).unwrap();
    out[0]
        .to_plain_array_view::<f32>()
        .unwrap()
        .iter()
        .copied()
        .collect()
}

#[test]
fn leaky_relu_rewrite_keeps_outputs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    for name in ["d3-mh-s0", "d3-sh-s0"] {
        let onnx = root.join(format!("{name}.onnx"));
        if !onnx.exists() {
            eprintln!("skipping {name}: not committed");
            continue;
        }
        let meta = quadposnet::nn::ModelMeta::load_for(&onnx).unwrap();
        let shapes: Vec<Vec<usize>> = meta.inputs.iter().map(|i| i.shape.clone()).collect();
        let proto = tract_onnx::onnx().proto_model_for_path(&onnx).unwrap();
        let mut fused = proto.clone();
        let n = quadposnet::nn::tract::fuse_leaky_relu(&mut fused);
        let leaky = |p: &tract_onnx::pb::ModelProto| {
            p.graph
                .as_ref()
                .unwrap()
                .node
                .iter()
                .filter(|n| n.op_type == "LeakyRelu")
                .count()
        };
        assert!(n > 0, "{name}: nothing rewritten");
        assert_eq!(leaky(&fused), n);
        let left = |p: &tract_onnx::pb::ModelProto, op: &str| {
            p.graph
                .as_ref()
                .unwrap()
                .node
                .iter()
                .filter(|n| n.op_type == op)
                .count()
        };
        assert_eq!(left(&fused, "Neg"), 0, "{name}: a Neg left over");
        assert_eq!(left(&fused, "Sub"), 0, "{name}: a Sub left over");
        let (a, b) = (run(&proto, &shapes), run(&fused, &shapes));
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert!(
                (x - y).abs() <= 1e-4 * (1.0 + x.abs()),
                "{name}: {x} vs {y}"
            );
        }
        // idempotent: nothing left to rewrite
        assert_eq!(quadposnet::nn::tract::fuse_leaky_relu(&mut fused), 0);
    }
}
