//! ONNX bombs: tiny hand-made files that declare huge tensors. Before, tract tried a 240 GB
//! allocation and the process aborted (SIGABRT in `model check` and `run`); now each is refused
//! before tract loads it, with an error naming the file and the tensor or node.

use prost::Message;
use quadposnet::nn::guard::MAX_TENSOR_ELEMS;
use quadposnet::nn::meta::{ModelMeta, OutputKind, TensorSpec, FORMAT};
use quadposnet::nn::{model_check, ModelError, TractRegressor};
use tract_onnx::pb;

const N: i64 = 100;

fn value_info(name: &str, dims: &[i64]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            denotation: String::new(),
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: 1,
                shape: Some(pb::TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| Dimension {
                            denotation: String::new(),
                            value: Some(Value::DimValue(*d)),
                        })
                        .collect(),
                }),
            })),
        }),
        ..Default::default()
    }
}

fn node(op: &str, ins: &[&str], out: &str) -> pb::NodeProto {
    pb::NodeProto {
        op_type: op.into(),
        input: ins.iter().map(|s| s.to_string()).collect(),
        output: vec![out.into()],
        name: out.into(),
        ..Default::default()
    }
}

fn int64s(name: &str, v: &[i64]) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: vec![v.len() as i64],
        data_type: 7,
        int64_data: v.to_vec(),
        ..Default::default()
    }
}

fn model(window: i64, nodes: Vec<pb::NodeProto>, init: Vec<pb::TensorProto>) -> Vec<u8> {
    pb::ModelProto {
        ir_version: 8,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        graph: Some(pb::GraphProto {
            name: "bomb".into(),
            input: vec![value_info("x", &[1, 6, window])],
            output: vec![value_info("y", &[1, 3])],
            initializer: init,
            node: nodes,
            ..Default::default()
        }),
        ..Default::default()
    }
    .encode_to_vec()
}

fn meta(window: usize) -> ModelMeta {
    let ch: Vec<String> = quadposnet::dataset::window::CHANNELS
        .iter()
        .map(|s| s.to_string())
        .collect();
    ModelMeta {
        format: FORMAT.into(),
        arch: "bomb".into(),
        dataset: "none".into(),
        imu: "IMU".into(),
        window,
        context: 1,
        stack: Vec::new(),
        stride: 50.min(window),
        rate_hz: 100.0,
        input_frame: "body_frd".into(),
        channels: ch.clone(),
        norm_mean: vec![0.0; 6],
        norm_std: vec![1.0; 6],
        output: OutputKind::DpNed,
        inputs: vec![TensorSpec {
            name: "x".into(),
            shape: vec![1, 6, window],
            channels: ch,
        }],
        outputs: vec![TensorSpec {
            name: "y".into(),
            shape: vec![1, 3],
            channels: OutputKind::DpNed.components(),
        }],
        seed: 0,
        split_file: String::new(),
        split_sha256: String::new(),
        git_commit: String::new(),
        onnx_sha256: String::new(),
        training: None,
        metrics: None,
    }
}

/// `x[1,6,N]` → mean over time `[1,6]` → first three channels `y[1,3]`: a valid graph, so
/// only the bomb added to it can make it fail.
fn tail() -> (Vec<pb::NodeProto>, Vec<pb::TensorProto>) {
    tail_from("x")
}

/// The same from another `[1,6,…]` tensor.
fn tail_from(input: &str) -> (Vec<pb::NodeProto>, Vec<pb::TensorProto>) {
    let mean = pb::NodeProto {
        attribute: vec![
            pb::AttributeProto {
                name: "axes".into(),
                r#type: 7,
                ints: vec![2],
                ..Default::default()
            },
            pb::AttributeProto {
                name: "keepdims".into(),
                r#type: 2,
                i: 0,
                ..Default::default()
            },
        ],
        ..node("ReduceMean", &[input], "m")
    };
    (
        vec![mean, node("Slice", &["m", "s0", "s1", "ax"], "y")],
        vec![int64s("s0", &[0]), int64s("s1", &[3]), int64s("ax", &[1])],
    )
}

/// Writes `onnx` + sidecar, runs `model check` and a load; both must fail with `needle`.
fn refused(name: &str, onnx: Vec<u8>, meta: ModelMeta, needle: &str) {
    assert!(onnx.len() < 1000, "{name}: {} bytes", onnx.len());
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join(format!("{name}.onnx"));
    std::fs::write(&f, onnx).unwrap();
    // the sidecar as written; window sizes above the sidecar limit are written by hand
    let text = toml::to_string(&meta).unwrap();
    std::fs::write(f.with_extension("toml"), text).unwrap();
    for e in [
        model_check(&f).unwrap_err(),
        TractRegressor::load(&f).unwrap_err(),
    ] {
        let s = e.to_string();
        assert!(
            s.contains(&format!("{name}.onnx")) || s.contains(&format!("{name}.toml")),
            "{name}: {s}"
        );
        assert!(s.contains(needle), "{name}: {s}");
        assert!(
            !matches!(e, ModelError::Tract { .. }),
            "{name}: refused by tract, not before it: {s}"
        );
    }
}

#[test]
fn the_graph_without_a_bomb_loads() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("plain.onnx");
    let (nodes, init) = tail();
    std::fs::write(&f, model(N, nodes, init)).unwrap();
    meta(N as usize).save_for(&f).unwrap();
    model_check(&f).unwrap();
}

#[test]
fn a_huge_declared_window_is_refused_by_the_sidecar_check() {
    // the reported bomb: input [1, 6, 10^10] and a sidecar to match = 240 GB of f32
    let w = 10_000_000_000i64;
    let (nodes, init) = tail();
    refused("window", model(w, nodes, init), meta(w as usize), "window");
}

#[test]
fn a_huge_input_shape_is_refused_before_tract() {
    // the graph declares it; a sane sidecar says 100 (checked before the IO comparison)
    let (nodes, init) = tail();
    let onnx = model(10_000_000_000, nodes, init);
    refused("input", onnx, meta(N as usize), "input \"x\"");
}

#[test]
fn a_huge_initializer_is_refused_before_tract() {
    let (mut nodes, mut init) = tail();
    init.push(pb::TensorProto {
        name: "W".into(),
        dims: vec![60_000, 1_000_000],
        data_type: 1,
        ..Default::default()
    });
    nodes.push(node("Identity", &["W"], "w_unused"));
    refused(
        "initializer",
        model(N, nodes, init),
        meta(N as usize),
        "\"W\"",
    );
    // and one whose data does not match its dims
    let (nodes, mut init) = tail();
    init.push(pb::TensorProto {
        name: "V".into(),
        dims: vec![4, 4],
        data_type: 1,
        raw_data: vec![0; 12],
        ..Default::default()
    });
    refused("short", model(N, nodes, init), meta(N as usize), "\"V\"");
}

#[test]
fn constant_of_shape_with_a_huge_shape_is_refused_before_tract() {
    // a 240 GB zero tensor, evaluated by tract's analysis as soon as the shape is constant
    let (mut nodes, mut init) = tail();
    init.push(int64s("big", &[60_000, 1_000_000]));
    nodes.push(node("ConstantOfShape", &["big"], "zeros"));
    refused(
        "cos",
        model(N, nodes, init),
        meta(N as usize),
        "ConstantOfShape",
    );
    // the same size computed from the input's shape cannot be bounded: refused too
    let (mut nodes, mut init) = tail();
    init.push(int64s("more", &[1_000_000_000]));
    nodes.push(node("Shape", &["x"], "sx"));
    nodes.push(pb::NodeProto {
        attribute: vec![pb::AttributeProto {
            name: "axis".into(),
            r#type: 2,
            i: 0,
            ..Default::default()
        }],
        ..node("Concat", &["sx", "more"], "shape2")
    });
    nodes.push(node("ConstantOfShape", &["shape2"], "zeros2"));
    refused("cos2", model(N, nodes, init), meta(N as usize), "computed");
}

#[test]
fn expand_range_and_tile_with_huge_constants_are_refused() {
    let (mut nodes, mut init) = tail();
    init.push(int64s("big", &[1, 6, N, 100_000_000]));
    nodes.push(node("Unsqueeze", &["x", "ax3"], "x4"));
    init.push(int64s("ax3", &[3]));
    nodes.push(node("Expand", &["x4", "big"], "e"));
    refused("expand", model(N, nodes, init), meta(N as usize), "Expand");

    let (mut nodes, mut init) = tail();
    for (n, v) in [("r0", 0i64), ("r1", 60_000_000_000), ("r2", 1)] {
        init.push(pb::TensorProto {
            name: n.into(),
            dims: vec![],
            data_type: 7,
            int64_data: vec![v],
            ..Default::default()
        });
    }
    nodes.push(node("Range", &["r0", "r1", "r2"], "r"));
    refused("range", model(N, nodes, init), meta(N as usize), "Range");

    // the repeats alone are within the limit; the output ([1, 6, 100 × 2^24]) is not: caught
    // after tract's analysis, before anything is allocated
    let (mut nodes, mut init) = tail_from("t");
    init.push(int64s("reps", &[1, 1, MAX_TENSOR_ELEMS as i64]));
    nodes.insert(0, node("Tile", &["x", "reps"], "t"));
    refused("tile", model(N, nodes, init), meta(N as usize), "above");
}
