//! Declared-size checks on an ONNX graph before tract builds anything from it.
//!
//! An ONNX file is a recipe: a 250-byte graph can declare a tensor of 6 × 10¹⁰ floats (an input
//! shape, an initializer's dims, or the shape fed to `ConstantOfShape`), and tract then asks
//! for a 240 GB allocation, which aborts the process (SIGABRT, no error to report). The daemon
//! and `model check` therefore read the protobuf first and refuse, with an error naming the
//! tensor or node, any of:
//!
//! - a tensor (initializer, `Constant` value, tensor attribute, in any subgraph) whose dims are
//!   negative or whose element count exceeds [`MAX_TENSOR_ELEMS`], whose data does not match its
//!   declared size, or whose data is external;
//! - a declared input, output or intermediate shape above [`MAX_TENSOR_ELEMS`];
//! - a node whose output size comes from a constant operand (`ConstantOfShape`, `Expand`,
//!   `Tile`, `Reshape`, `Range`, `Resize`, `Pad`, `OneHot`) or a `shape` attribute above it,
//!   and a `ConstantOfShape`, `Expand`, `Tile` or `OneHot` whose size operand is computed
//!   rather than constant (it cannot be bounded before tract evaluates it);
//! - initializers together above [`MAX_TOTAL_PARAMS`].
//!
//! After tract's type analysis, [`check_typed_facts`] bounds every intermediate tensor whose
//! shape is then known, before the plan is optimised and allocated. The QuadPosNet models hold
//! about 10⁵–10⁶ parameters and no tensor above 10⁵ elements, far below the limits.

use std::collections::HashMap;

use tract_onnx::pb;
use tract_onnx::prelude::*;

/// Most elements any one tensor of a model may declare (2^24 ≈ 16.8 M: 64 MB of f32).
pub const MAX_TENSOR_ELEMS: u64 = 1 << 24;
/// Most elements all initializers together may hold (2^26 ≈ 67 M: 256 MB of f32).
pub const MAX_TOTAL_PARAMS: u64 = 1 << 26;
/// Deepest nesting of subgraphs (If/Loop/Scan bodies) examined.
const MAX_GRAPH_DEPTH: usize = 16;

/// Size in bytes of one element of an ONNX data type; `None` for strings and unknown types.
fn elem_size(data_type: i32) -> Option<u64> {
    Some(match data_type {
        2 | 3 | 9 => 1,        // UINT8, INT8, BOOL
        4 | 5 | 10 | 16 => 2,  // UINT16, INT16, FLOAT16, BFLOAT16
        1 | 6 | 12 => 4,       // FLOAT, INT32, UINT32
        7 | 11 | 13 | 14 => 8, // INT64, DOUBLE, UINT64, COMPLEX64
        15 => 16,              // COMPLEX128
        _ => return None,
    })
}

/// Element count of `dims`, if all are non-negative and the product is at most `max`.
fn bounded_product(dims: impl IntoIterator<Item = i64>, max: u64) -> Result<u64, String> {
    let mut n: u64 = 1;
    for d in dims {
        if d < 0 {
            return Err(format!("negative dimension {d}"));
        }
        n = n
            .checked_mul(d as u64)
            .filter(|&n| n <= max)
            .ok_or_else(|| format!("more than {max} elements"))?;
    }
    Ok(n)
}

fn check_tensor(what: &str, t: &pb::TensorProto) -> Result<u64, String> {
    let name = if t.name.is_empty() {
        "(unnamed)"
    } else {
        &t.name
    };
    let bad = |msg: String| Err(format!("{what} {name:?}: {msg}"));
    let n = match bounded_product(t.dims.iter().copied(), MAX_TENSOR_ELEMS) {
        Ok(n) => n,
        Err(e) => return bad(format!("dims {:?}: {e}", t.dims)),
    };
    if t.data_location == Some(pb::tensor_proto::DataLocation::External as i32)
        || !t.external_data.is_empty()
    {
        return bad("external data is not supported".into());
    }
    if !t.raw_data.is_empty() {
        if let Some(size) = elem_size(t.data_type) {
            if t.raw_data.len() as u64 != n * size {
                return bad(format!(
                    "dims {:?} need {} bytes, raw data has {}",
                    t.dims,
                    n * size,
                    t.raw_data.len()
                ));
            }
        }
        return Ok(n);
    }
    let typed = [
        t.float_data.len(),
        t.int32_data.len(),
        t.int64_data.len(),
        t.double_data.len(),
        t.uint64_data.len(),
        t.string_data.len(),
    ]
    .into_iter()
    .max()
    .unwrap_or(0) as u64;
    // complex types store two values per element
    let per = if matches!(t.data_type, 14 | 15) { 2 } else { 1 };
    if typed != n * per {
        return bad(format!(
            "dims {:?} declare {n} elements, the data holds {}",
            t.dims,
            typed / per
        ));
    }
    Ok(n)
}

fn check_value_info(what: &str, v: &pb::ValueInfoProto) -> Result<(), String> {
    use pb::tensor_shape_proto::dimension::Value;
    let Some(pb::type_proto::Value::TensorType(t)) =
        v.r#type.as_ref().and_then(|t| t.value.as_ref())
    else {
        return Ok(());
    };
    let Some(shape) = &t.shape else {
        return Ok(());
    };
    let dims: Vec<i64> = shape
        .dim
        .iter()
        .filter_map(|d| match d.value {
            Some(Value::DimValue(x)) => Some(x),
            _ => None, // symbolic: bound later by the concrete facts
        })
        .collect();
    bounded_product(dims.iter().copied(), MAX_TENSOR_ELEMS)
        .map(|_| ())
        .map_err(|e| format!("{what} {:?}: declared shape {dims:?}: {e}", v.name))
}

/// Integer values of a constant tensor (INT64 or INT32, raw or typed), if it is small.
fn tensor_ints(t: &pb::TensorProto) -> Option<Vec<i64>> {
    match t.data_type {
        7 if !t.raw_data.is_empty() => Some(
            t.raw_data
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                .collect(),
        ),
        7 => Some(t.int64_data.clone()),
        6 if !t.raw_data.is_empty() => Some(
            t.raw_data
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes(c.try_into().unwrap_or([0; 4])) as i64)
                .collect(),
        ),
        6 => Some(t.int32_data.iter().map(|&v| v as i64).collect()),
        _ => None,
    }
}

/// Numeric values of a constant scalar or vector, as f64.
fn tensor_f64s(t: &pb::TensorProto) -> Option<Vec<f64>> {
    if let Some(v) = tensor_ints(t) {
        return Some(v.into_iter().map(|x| x as f64).collect());
    }
    match t.data_type {
        1 if !t.raw_data.is_empty() => Some(
            t.raw_data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap_or([0; 4])) as f64)
                .collect(),
        ),
        1 => Some(t.float_data.iter().map(|&v| v as f64).collect()),
        11 if !t.raw_data.is_empty() => Some(
            t.raw_data
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                .collect(),
        ),
        11 => Some(t.double_data.clone()),
        _ => None,
    }
}

/// What the graph's constants are, by value name.
enum Const<'a> {
    Tensor(&'a pb::TensorProto),
    Ints(Vec<i64>),
}

fn check_graph(g: &pb::GraphProto, depth: usize, total: &mut u64) -> Result<(), String> {
    if depth > MAX_GRAPH_DEPTH {
        return Err(format!("subgraphs nested deeper than {MAX_GRAPH_DEPTH}"));
    }
    let mut consts: HashMap<&str, Const> = HashMap::new();
    for t in &g.initializer {
        let n = check_tensor("initializer", t)?;
        *total = total.saturating_add(n);
        if *total > MAX_TOTAL_PARAMS {
            return Err(format!(
                "initializers hold more than {MAX_TOTAL_PARAMS} elements in all"
            ));
        }
        consts.insert(t.name.as_str(), Const::Tensor(t));
    }
    if !g.sparse_initializer.is_empty() {
        return Err("sparse initializers are not supported".into());
    }
    for (what, list) in [
        ("input", &g.input),
        ("output", &g.output),
        ("value", &g.value_info),
    ] {
        for v in list {
            check_value_info(what, v)?;
        }
    }
    for node in &g.node {
        let label = format!("node {:?} ({})", node.name, node.op_type);
        for a in &node.attribute {
            if let Some(t) = &a.t {
                check_tensor(&format!("{label} attribute {}", a.name), t)?;
            }
            for t in &a.tensors {
                check_tensor(&format!("{label} attribute {}", a.name), t)?;
            }
            if a.sparse_tensor.is_some() || !a.sparse_tensors.is_empty() {
                return Err(format!("{label}: sparse tensors are not supported"));
            }
            if let Some(sub) = &a.g {
                check_graph(sub, depth + 1, total).map_err(|e| format!("{label}: {e}"))?;
            }
            for sub in &a.graphs {
                check_graph(sub, depth + 1, total).map_err(|e| format!("{label}: {e}"))?;
            }
            if a.name == "shape" && !a.ints.is_empty() {
                bounded_product(a.ints.iter().copied(), MAX_TENSOR_ELEMS)
                    .map_err(|e| format!("{label}: shape {:?}: {e}", a.ints))?;
            }
        }
        if node.op_type == "Constant" {
            if let Some(out) = node.output.first() {
                for a in &node.attribute {
                    match a.name.as_str() {
                        "value" => {
                            if let Some(t) = &a.t {
                                consts.insert(out.as_str(), Const::Tensor(t));
                            }
                        }
                        "value_ints" => {
                            consts.insert(out.as_str(), Const::Ints(a.ints.clone()));
                        }
                        "value_int" => {
                            consts.insert(out.as_str(), Const::Ints(vec![a.i]));
                        }
                        _ => {}
                    }
                }
            }
            continue;
        }
        let ints = |k: usize| -> Option<Vec<i64>> {
            match consts.get(node.input.get(k)?.as_str())? {
                Const::Tensor(t) => tensor_ints(t),
                Const::Ints(v) => Some(v.clone()),
            }
        };
        let f64s = |k: usize| -> Option<Vec<f64>> {
            match consts.get(node.input.get(k)?.as_str())? {
                Const::Tensor(t) => tensor_f64s(t),
                Const::Ints(v) => Some(v.iter().map(|&x| x as f64).collect()),
            }
        };
        let size_from = |k: usize, what: &str| -> Result<(), String> {
            match ints(k) {
                // Reshape: -1 (inferred) and 0 (copied) are bounded by the input's own size
                Some(v) => bounded_product(v.iter().map(|&d| d.max(1)), MAX_TENSOR_ELEMS)
                    .map(|_| ())
                    .map_err(|e| format!("{label}: {what} {v:?}: {e}")),
                None => Ok(()),
            }
        };
        // ops that create data of a size given by an operand: the operand must be a constant
        // we can bound (tract would evaluate a computed one during its analysis, unchecked)
        let creates = match node.op_type.as_str() {
            "ConstantOfShape" => Some((0, "shape")),
            "Expand" => Some((1, "shape")),
            "Tile" => Some((1, "repeats")),
            "OneHot" => Some((1, "depth")),
            _ => None,
        };
        if let Some((k, what)) = creates {
            if node.input.get(k).is_some_and(|i| !i.is_empty()) && ints(k).is_none() {
                return Err(format!(
                    "{label}: its {what} is computed, not a constant, so its size cannot be \
                     checked before loading"
                ));
            }
        }
        match node.op_type.as_str() {
            "ConstantOfShape" => size_from(0, "shape")?,
            "Expand" | "Reshape" => size_from(1, "shape")?,
            "Tile" => size_from(1, "repeats")?,
            "Resize" => size_from(3, "sizes")?,
            "OneHot" => size_from(1, "depth")?,
            "Pad" => {
                if let Some(p) = ints(1) {
                    if p.iter().any(|&x| x.unsigned_abs() > MAX_TENSOR_ELEMS) {
                        return Err(format!("{label}: pads {p:?} above {MAX_TENSOR_ELEMS}"));
                    }
                }
            }
            "Range" => {
                let first = |v: Option<Vec<f64>>| v.and_then(|v| v.first().copied());
                if let (Some(s), Some(l), Some(d)) =
                    (first(f64s(0)), first(f64s(1)), first(f64s(2)))
                {
                    let n = ((l - s) / d).ceil();
                    if n.is_nan() || n > MAX_TENSOR_ELEMS as f64 {
                        return Err(format!(
                            "{label}: range {s}..{l} step {d}: more than {MAX_TENSOR_ELEMS} elements"
                        ));
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// Checks every size the graph declares; the error names the tensor or node.
pub fn check_declared_sizes(proto: &pb::ModelProto) -> Result<(), String> {
    let Some(g) = proto.graph.as_ref() else {
        return Err("the file holds no graph".into());
    };
    let mut total = 0;
    check_graph(g, 0, &mut total)
}

/// After type analysis: every tensor whose shape is known must stay within
/// [`MAX_TENSOR_ELEMS`] (checked before the plan allocates anything).
pub fn check_typed_facts(model: &TypedModel) -> Result<(), String> {
    for node in &model.nodes {
        for (k, out) in node.outputs.iter().enumerate() {
            let Some(shape) = out.fact.shape.as_concrete() else {
                continue;
            };
            let n = shape
                .iter()
                .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64))
                .filter(|&n| n <= MAX_TENSOR_ELEMS);
            if n.is_none() {
                return Err(format!(
                    "node {:?} output {k}: shape {shape:?} is above {MAX_TENSOR_ELEMS} elements",
                    node.name
                ));
            }
        }
    }
    Ok(())
}
