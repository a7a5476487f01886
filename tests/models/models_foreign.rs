//! `model check` accepts an ONNX model from another exporter (as PyTorch would write it:
//! named inputs `acc`/`gyro`, a symbolic batch dim, native LeakyRelu and Gemm) when its sidecar
//! follows the contract, and computes what the graph says.

use prost::Message;
use quadposnet::engine::regressor::{ImuWindow, OutputFrame, Regressor};
use quadposnet::nn::meta::{ModelMeta, OutputKind, TensorSpec, FORMAT};
use quadposnet::nn::{model_check, TractRegressor};
use tract_onnx::pb;

const N: i64 = 100;

fn value_info(name: &str, dims: &[Option<i64>]) -> pb::ValueInfoProto {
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
                            value: Some(match d {
                                Some(v) => Value::DimValue(*v),
                                None => Value::DimParam("batch".into()),
                            }),
                        })
                        .collect(),
                }),
            })),
        }),
        ..Default::default()
    }
}

fn node(op: &str, ins: &[&str], out: &str, attrs: Vec<pb::AttributeProto>) -> pb::NodeProto {
    pb::NodeProto {
        op_type: op.into(),
        input: ins.iter().map(|s| s.to_string()).collect(),
        output: vec![out.into()],
        name: out.into(),
        attribute: attrs,
        ..Default::default()
    }
}

fn int_attr(name: &str, i: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: 2,
        i,
        ..Default::default()
    }
}

/// A linear model through LeakyRelu(0.01): output 0 = mean of the (normalised) acc z
/// samples, output 1 = mean of gyro x, output 2 = 0.
fn foreign_model() -> Vec<u8> {
    let k = (6 * N) as usize;
    let mut w = vec![0f32; k * 3];
    for s in 0..N as usize {
        w[(2 * N as usize + s) * 3] = 1.0 / N as f32; // acc z → out 0
        w[(3 * N as usize + s) * 3 + 1] = 1.0 / N as f32; // gyro x → out 1
    }
    let init = |name: &str, dims: Vec<i64>, data: Vec<f32>| pb::TensorProto {
        name: name.into(),
        dims,
        data_type: 1,
        float_data: data,
        ..Default::default()
    };
    let graph = pb::GraphProto {
        name: "foreign".into(),
        input: vec![
            value_info("acc", &[None, Some(3), Some(N)]),
            value_info("gyro", &[None, Some(3), Some(N)]),
        ],
        output: vec![value_info("dp", &[None, Some(3)])],
        initializer: vec![
            init("W", vec![6 * N, 3], w),
            init("b", vec![3], vec![0.0; 3]),
        ],
        node: vec![
            node("Concat", &["acc", "gyro"], "x", vec![int_attr("axis", 1)]),
            node("Flatten", &["x"], "xf", vec![int_attr("axis", 1)]),
            node("Gemm", &["xf", "W", "b"], "y", vec![]),
            node(
                "LeakyRelu",
                &["y"],
                "dp",
                vec![pb::AttributeProto {
                    name: "alpha".into(),
                    r#type: 1,
                    f: 0.01,
                    ..Default::default()
                }],
            ),
        ],
        ..Default::default()
    };
    let model = pb::ModelProto {
        ir_version: 8,
        producer_name: "hand-written (stands in for torch.onnx)".into(),
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        graph: Some(graph),
        ..Default::default()
    };
    model.encode_to_vec()
}

fn meta() -> ModelMeta {
    let ch = |r: std::ops::Range<usize>| -> Vec<String> {
        quadposnet::dataset::window::CHANNELS[r]
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    ModelMeta {
        format: FORMAT.into(),
        arch: "foreign".into(),
        dataset: "none".into(),
        imu: "IMU".into(),
        window: N as usize,
        context: 1,
        stack: Vec::new(),
        stride: 50,
        rate_hz: 100.0,
        input_frame: "body_frd".into(),
        channels: ch(0..6),
        norm_mean: vec![0.0; 6],
        norm_std: vec![1.0, 1.0, 1.0, 0.5, 1.0, 1.0],
        output: OutputKind::DpNed,
        inputs: vec![
            TensorSpec {
                name: "acc".into(),
                shape: vec![1, 3, N as usize],
                channels: ch(0..3),
            },
            TensorSpec {
                name: "gyro".into(),
                shape: vec![1, 3, N as usize],
                channels: ch(3..6),
            },
        ],
        outputs: vec![TensorSpec {
            name: "dp".into(),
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

#[test]
fn foreign_model_with_dynamic_batch_passes_check_and_computes_its_graph() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("foreign.onnx");
    std::fs::write(&f, foreign_model()).unwrap();
    meta().save_for(&f).unwrap();
    let rep = model_check(&f).unwrap();
    assert_eq!(rep.params, 6 * N as usize * 3 + 3, "{:?}", rep.lines);
    // Hover: acc z = −9.81 → LeakyRelu(−9.81) = −0.0981; gyro x = 0.
    assert!(
        (rep.hover_output[0] + 0.0981).abs() < 1e-5,
        "{:?}",
        rep.hover_output
    );
    let mut r = TractRegressor::load(&f).unwrap();
    assert_eq!(r.output_frame(), OutputFrame::Ned);
    let w = ImuWindow {
        acc_frd_mps2: vec![[0.0, 0.0, 9.0]; N as usize],
        gyro_frd_rps: vec![[0.25, 0.0, 0.0]; N as usize],
    };
    let p = r.predict(&w).unwrap();
    // acc z 9 → 9; gyro x 0.25 normalised by std 0.5 → 0.5.
    assert!(
        (p.dp_m[0] - 9.0).abs() < 1e-4 && (p.dp_m[1] - 0.5).abs() < 1e-5,
        "{p:?}"
    );
}

#[test]
fn foreign_model_with_swapped_input_order_in_sidecar_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("foreign.onnx");
    std::fs::write(&f, foreign_model()).unwrap();
    let mut m = meta();
    m.inputs.swap(0, 1);
    m.save_for(&f).unwrap();
    let e = model_check(&f).unwrap_err().to_string();
    assert!(
        e.contains("input 0 is named \"acc\" in ONNX, \"gyro\" in metadata"),
        "{e}"
    );
}
