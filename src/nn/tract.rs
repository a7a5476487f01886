//! [`TractRegressor`]: a QuadPosNet / QuadNet ONNX model run by tract behind the engine's seam.
//!
//! The model is loaded once into a runnable plan with every input fixed at batch 1 (the shape
//! the sidecar declares) and one spawned state that is reused for every call, with its input
//! tensors: each window is normalised straight into them. At load the ONNX inputs and outputs
//! are checked against the sidecar; any mismatch is a [`ModelError`].
//!
//! Every convolution with a kernel wider than 1 is planned as a "lazy im2col" matrix product
//! (tract's `TRACT_LAZY_IM2COL_MIN_KERNEL` knob, scoped to this load): the patches are read
//! straight from the layer input by the matmul's packer instead of first being copied into an
//! im2col buffer. The products run the same kernels over the same operands in the same order,
//! so the outputs are bit-identical to the eager plan (`tests/models/nn_plan.rs`); the copy it saves
//! was a tenth of the time per window (`examples/tract_profile.rs`).

use std::path::{Path, PathBuf};

use tract_onnx::pb;
use tract_onnx::prelude::*;

use super::meta::{ModelMeta, OutputKind};
use super::{sha256_hex, ModelError};
use crate::engine::regressor::{
    ImuWindow, OutputFrame, Prediction, Regressor, RegressorError, WindowSpec,
};

/// A tract-backed regressor.
pub struct TractRegressor {
    path: PathBuf,
    meta: ModelMeta,
    chan_idx: Vec<Vec<usize>>,
    state: TypedSimpleState,
    /// One tensor per model input, refilled in place for every window (the plan holds its
    /// reference only during a run).
    inputs: Vec<Arc<Tensor>>,
    /// The canonical 6 × len layout of the window being predicted.
    channels: Vec<f32>,
}

/// Why the engine refuses a context model (`context` > 1 in the sidecar).
pub const CONTEXT_NOT_IN_ENGINE: &str = "a context model (sidecar context > 1) takes several \
     successive windows; the daemon engine feeds one window, so it runs only in `eval`";

/// Why the engine refuses a stacked-channel model (sidecar `stack`).
pub const STACK_NOT_IN_ENGINE: &str = "a stacked-channel model (sidecar stack) takes the \
     windows of several IMUs at once; the daemon engine feeds one IMU, so it runs only in `eval`";

/// Tract knobs for planning our models (see the module docs); scoped to the load.
pub const PLAN_KNOBS: &[(&str, &str)] = &[("TRACT_LAZY_IM2COL_MIN_KERNEL", "2")];

impl std::fmt::Debug for TractRegressor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TractRegressor")
            .field("path", &self.path)
            .field("arch", &self.meta.arch)
            .field("dataset", &self.meta.dataset)
            .finish()
    }
}

fn tract_err(path: &Path, e: impl std::fmt::Display) -> ModelError {
    ModelError::Tract {
        path: path.to_path_buf(),
        msg: format!("{e:#}"),
    }
}

/// Names and declared shapes (`None` for symbolic or missing dims) of a graph's real inputs
/// (initializers listed as inputs by old exporters are skipped) and outputs.
#[allow(clippy::type_complexity)]
pub fn proto_io(
    proto: &pb::ModelProto,
) -> (
    Vec<(String, Vec<Option<i64>>)>,
    Vec<(String, Vec<Option<i64>>)>,
) {
    let Some(g) = proto.graph.as_ref() else {
        return (vec![], vec![]);
    };
    let inits: std::collections::HashSet<&str> =
        g.initializer.iter().map(|t| t.name.as_str()).collect();
    let dims = |v: &pb::ValueInfoProto| -> Vec<Option<i64>> {
        match v.r#type.as_ref().and_then(|t| t.value.as_ref()) {
            Some(pb::type_proto::Value::TensorType(t)) => t
                .shape
                .as_ref()
                .map(|s| {
                    s.dim
                        .iter()
                        .map(|d| match d.value {
                            Some(pb::tensor_shape_proto::dimension::Value::DimValue(x)) => Some(x),
                            _ => None,
                        })
                        .collect()
                })
                .unwrap_or_default(),
            None => vec![],
        }
    };
    let ins = g
        .input
        .iter()
        .filter(|i| !inits.contains(i.name.as_str()))
        .map(|i| (i.name.clone(), dims(i)))
        .collect();
    let outs = g.output.iter().map(|o| (o.name.clone(), dims(o))).collect();
    (ins, outs)
}

/// Checks the ONNX graph's declared IO against the sidecar; returns a description of the first
/// mismatch.
pub fn check_io_against_meta(proto: &pb::ModelProto, meta: &ModelMeta) -> Result<(), String> {
    let (ins, outs) = proto_io(proto);
    if ins.len() != meta.inputs.len() {
        return Err(format!(
            "ONNX has {} inputs {:?}, metadata declares {} {:?}",
            ins.len(),
            ins.iter().map(|i| &i.0).collect::<Vec<_>>(),
            meta.inputs.len(),
            meta.inputs.iter().map(|i| &i.name).collect::<Vec<_>>()
        ));
    }
    for (k, ((name, dims), spec)) in ins.iter().zip(&meta.inputs).enumerate() {
        if *name != spec.name {
            return Err(format!(
                "input {k} is named {name:?} in ONNX, {:?} in metadata",
                spec.name
            ));
        }
        check_dims(&format!("input {name:?}"), dims, &spec.shape)?;
    }
    if outs.len() != meta.outputs.len() {
        return Err(format!(
            "ONNX has {} outputs {:?}, metadata declares {} {:?}",
            outs.len(),
            outs.iter().map(|o| &o.0).collect::<Vec<_>>(),
            meta.outputs.len(),
            meta.outputs.iter().map(|o| &o.name).collect::<Vec<_>>()
        ));
    }
    for (k, ((name, dims), spec)) in outs.iter().zip(&meta.outputs).enumerate() {
        if *name != spec.name {
            let what = if k == 0 {
                "output"
            } else {
                "log-variance output"
            };
            return Err(format!(
                "{what} is named {name:?} in ONNX, {:?} in metadata",
                spec.name
            ));
        }
        check_dims(&format!("output {name:?}"), dims, &spec.shape)?;
    }
    Ok(())
}

fn check_dims(what: &str, dims: &[Option<i64>], want: &[usize]) -> Result<(), String> {
    // An exporter may leave shapes out; tract then infers them and the output check catches it.
    if dims.is_empty() {
        return Ok(());
    }
    if dims.len() != want.len() {
        return Err(format!(
            "{what}: rank {} in ONNX, metadata shape {want:?}",
            dims.len()
        ));
    }
    for (k, (d, w)) in dims.iter().zip(want).enumerate() {
        if let Some(d) = d {
            if *d != *w as i64 {
                return Err(format!(
                    "{what}: dim {k} is {d} in ONNX, metadata shape {want:?}"
                ));
            }
        }
    }
    Ok(())
}

/// Rewrites the exportable LeakyReLU our burn nets emit (see `train::nets::leaky`),
/// `Sub(Relu(x), Mul(Relu(Neg(x)), α))`, into one ONNX `LeakyRelu(x, alpha = α)` node.
/// The two are the same function; tract fuses a `LeakyRelu` into the preceding convolution's
/// or matmul's kernel, where the five-node form costs three extra passes (and tensors) per
/// layer. Only rewrites when every intermediate feeds nothing else and α is a scalar
/// constant. Returns the number of rewrites.
pub fn fuse_leaky_relu(proto: &mut pb::ModelProto) -> usize {
    use std::collections::HashMap;
    let Some(g) = proto.graph.as_mut() else {
        return 0;
    };
    let scalar = |name: &str| -> Option<f32> {
        let t = g.initializer.iter().find(|t| t.name == name).or_else(|| {
            g.node
                .iter()
                .find(|n| n.op_type == "Constant" && n.output.first().is_some_and(|o| o == name))
                .and_then(|n| n.attribute.iter().find(|a| a.name == "value"))
                .and_then(|a| a.t.as_ref())
        })?;
        // FLOAT = 1, a single element
        if t.data_type != 1 || t.dims.iter().product::<i64>() != 1 {
            return None;
        }
        match (t.float_data.first(), t.raw_data.get(..4)) {
            (Some(v), _) => Some(*v),
            (None, Some(b)) => Some(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => None,
        }
    };
    let producer: HashMap<&str, usize> = g
        .node
        .iter()
        .enumerate()
        .flat_map(|(i, n)| n.output.iter().map(move |o| (o.as_str(), i)))
        .collect();
    let mut uses: HashMap<&str, usize> = HashMap::new();
    for n in &g.node {
        for i in &n.input {
            *uses.entry(i.as_str()).or_default() += 1;
        }
    }
    for o in &g.output {
        *uses.entry(o.name.as_str()).or_default() += 1;
    }
    let op_of = |name: &str, op: &str| -> Option<usize> {
        let i = *producer.get(name)?;
        (g.node[i].op_type == op && uses.get(name) == Some(&1)).then_some(i)
    };
    // (sub node, x, alpha, nodes to drop)
    let mut found: Vec<(usize, String, f32, [usize; 4])> = Vec::new();
    for (si, sub) in g.node.iter().enumerate() {
        if sub.op_type != "Sub" || sub.input.len() != 2 {
            continue;
        }
        let m = (|| {
            let ra = op_of(&sub.input[0], "Relu")?;
            let mu = op_of(&sub.input[1], "Mul")?;
            let x = g.node[ra].input.first()?;
            let mi = &g.node[mu].input;
            if mi.len() != 2 {
                return None;
            }
            let (rb, alpha) = match (op_of(&mi[0], "Relu"), op_of(&mi[1], "Relu")) {
                (Some(r), _) => (r, scalar(&mi[1])?),
                (None, Some(r)) => (r, scalar(&mi[0])?),
                _ => return None,
            };
            let ng = op_of(g.node[rb].input.first()?, "Neg")?;
            (g.node[ng].input.first()? == x).then(|| (si, x.clone(), alpha, [ra, mu, rb, ng]))
        })();
        found.extend(m);
    }
    if found.is_empty() {
        return 0;
    }
    let mut drop = vec![false; g.node.len()];
    for (si, x, alpha, dead) in &found {
        for d in dead {
            drop[*d] = true;
        }
        let sub = &mut g.node[*si];
        sub.op_type = "LeakyRelu".into();
        sub.input = vec![x.clone()];
        sub.attribute = vec![pb::AttributeProto {
            name: "alpha".into(),
            r#type: pb::attribute_proto::AttributeType::Float as i32,
            f: *alpha,
            ..Default::default()
        }];
    }
    let mut k = 0;
    g.node.retain(|_| {
        k += 1;
        !drop[k - 1]
    });
    found.len()
}

impl TractRegressor {
    /// Loads `onnx` with its sidecar `onnx.with_extension("toml")`.
    pub fn load(onnx: &Path) -> Result<Self, ModelError> {
        let meta = ModelMeta::load_for(onnx)?;
        Self::load_with_meta(onnx, meta)
    }

    /// Loads `onnx` against an already parsed sidecar.
    pub fn load_with_meta(onnx: &Path, meta: ModelMeta) -> Result<Self, ModelError> {
        let path = onnx.to_path_buf();
        let bytes = std::fs::read(onnx).map_err(|source| ModelError::Io {
            path: path.clone(),
            source,
        })?;
        if !meta.onnx_sha256.is_empty() {
            let actual = sha256_hex(&bytes);
            if actual != meta.onnx_sha256 {
                return Err(ModelError::Checksum {
                    path,
                    actual,
                    recorded: meta.onnx_sha256.clone(),
                });
            }
        }
        let chan_idx = meta
            .input_channel_indices()
            .map_err(|msg| ModelError::Meta {
                path: path.clone(),
                msg,
            })?;
        let onnx_fw = tract_onnx::onnx();
        let mut proto = onnx_fw
            .proto_model_for_read(&mut bytes.as_slice())
            .map_err(|e| tract_err(&path, e))?;
        super::guard::check_declared_sizes(&proto).map_err(|msg| ModelError::TooLarge {
            path: path.clone(),
            msg,
        })?;
        fuse_leaky_relu(&mut proto);
        check_io_against_meta(&proto, &meta).map_err(|msg| ModelError::Mismatch {
            path: path.clone(),
            msg,
        })?;
        let mut model = onnx_fw
            .model_for_proto_model(&proto)
            .map_err(|e| tract_err(&path, e))?;
        for (k, spec) in meta.inputs.iter().enumerate() {
            model = model
                .with_input_fact(k, f32::fact(spec.shape.clone()).into())
                .map_err(|e| tract_err(&path, e))?;
        }
        let knobs = tract_onnx::tract_core::knobs::KnobScope::new(PLAN_KNOBS.iter().copied())
            .map_err(|e| tract_err(&path, e))?;
        // type analysis, then a bound on every tensor it sized, then the plan (the same steps
        // as `InferenceModel::into_optimized`)
        let typed = knobs
            .enter(|| model.into_typed())
            .map_err(|e| tract_err(&path, e))?;
        super::guard::check_typed_facts(&typed).map_err(|msg| ModelError::TooLarge {
            path: path.clone(),
            msg,
        })?;
        let typed = knobs
            .enter(|| typed.into_optimized())
            .map_err(|e| tract_err(&path, e))?;
        for (k, spec) in meta.outputs.iter().enumerate() {
            let out_fact = typed.output_fact(k).map_err(|e| tract_err(&path, e))?;
            let want = &spec.shape;
            match out_fact.shape.as_concrete() {
                Some(s) if s == want.as_slice() => {}
                other => {
                    return Err(ModelError::Mismatch {
                        path,
                        msg: format!(
                            "output {} shape at batch 1 is {:?}, metadata says {want:?}",
                            spec.name,
                            other.map(|s| s.to_vec())
                        ),
                    })
                }
            }
            if out_fact.datum_type != f32::datum_type() {
                return Err(ModelError::Mismatch {
                    path,
                    msg: format!(
                        "output {} type {:?}, expected f32",
                        spec.name, out_fact.datum_type
                    ),
                });
            }
        }
        let state = knobs
            .enter(|| typed.into_runnable()?.spawn())
            .map_err(|e| tract_err(&path, e))?;
        let inputs = meta
            .inputs
            .iter()
            .map(|spec| Tensor::zero::<f32>(&spec.shape).map(Arc::new))
            .collect::<TractResult<Vec<_>>>()
            .map_err(|e| tract_err(&path, e))?;
        Ok(TractRegressor {
            path,
            meta,
            chan_idx,
            state,
            inputs,
            channels: Vec::new(),
        })
    }

    /// Refuses a context model (sidecar `context` > 1) or a stacked-channel model (sidecar
    /// `stack`) for the daemon engine, which feeds one window of one IMU per prediction.
    pub fn for_engine(self) -> Result<Self, ModelError> {
        let why = if self.meta.context > 1 {
            CONTEXT_NOT_IN_ENGINE
        } else if self.meta.imus() > 1 {
            STACK_NOT_IN_ENGINE
        } else {
            return Ok(self);
        };
        Err(ModelError::Meta {
            path: super::meta::sidecar_path(&self.path),
            msg: why.to_string(),
        })
    }

    /// The sidecar.
    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }

    /// The ONNX file it was loaded from.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// Runs the network on one window in the canonical layout (6 × len, channel-major, SI,
    /// body FRD, not normalised) and returns the raw output components.
    pub fn run_raw(&mut self, x_6xlen: &[f32]) -> Result<Vec<f32>, RegressorError> {
        Ok(self.run_raw_both(x_6xlen)?.0)
    }

    /// [`Self::run_raw`], and the raw log-variance components (ln m²) when the model has
    /// the optional second output.
    #[allow(clippy::type_complexity)]
    pub fn run_raw_both(
        &mut self,
        x_6xlen: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), RegressorError> {
        // a context model takes `context` successive windows at once, a stacked model the
        // windows of `stack` IMUs one after the other
        let len = self.meta.input_len();
        let nc = self.meta.canonical_channels();
        if x_6xlen.len() != nc * len {
            return Err(RegressorError::WrongLength {
                expected: len,
                got: x_6xlen.len() / nc,
            });
        }
        if x_6xlen.iter().any(|v| !v.is_finite()) {
            return Err(RegressorError::NonFinite);
        }
        let backend = |e: TractError| RegressorError::Backend(format!("{e:#}"));
        let mut inputs: TVec<TValue> = tvec![];
        for ((spec, idx), slot) in self
            .meta
            .inputs
            .iter()
            .zip(&self.chan_idx)
            .zip(&mut self.inputs)
        {
            if Arc::get_mut(slot).is_none() {
                // still referenced (not expected once a run is over): use a fresh tensor
                *slot = Arc::new(Tensor::zero::<f32>(&spec.shape).map_err(backend)?);
            }
            let t = Arc::get_mut(slot)
                .ok_or_else(|| backend(TractError::msg("input tensor shared")))?;
            let mut view = t.try_as_plain_ram_mut().map_err(backend)?;
            let buf = view.as_slice_mut::<f32>().map_err(backend)?;
            normalize_into(&self.meta, idx, x_6xlen, buf);
            inputs.push(TValue::from_const(slot.clone()));
        }
        let out = self
            .state
            .run(inputs)
            .map_err(|e| RegressorError::Backend(format!("{}: {e:#}", self.path.display())))?;
        let mut vs = Vec::with_capacity(out.len());
        for o in out.iter().take(self.meta.outputs.len()) {
            let v: Vec<f32> = o
                .try_as_plain_ram()
                .and_then(|p| Ok(p.as_slice::<f32>()?.to_vec()))
                .map_err(backend)?;
            if v.len() != self.meta.output.dim() {
                return Err(RegressorError::Backend(format!(
                    "output has {} values, expected {}",
                    v.len(),
                    self.meta.output.dim()
                )));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(RegressorError::NonFinite);
            }
            vs.push(v);
        }
        let lv = (vs.len() == 2).then(|| vs.swap_remove(1));
        let v = vs
            .into_iter()
            .next()
            .ok_or_else(|| RegressorError::Backend("the model returned no output".to_string()))?;
        Ok((v, lv))
    }

    /// One-sigma per component (m) from raw log-variances (ln m²), in the prediction's layout
    /// (QuadNet's (distance, down) → [distance, 0, down]); log-variances are clamped to ±30.
    pub fn sigma_from_log_var(kind: OutputKind, log_var: &[f32]) -> [f64; 3] {
        let s = |k: usize| (0.5 * f64::from(log_var[k]).clamp(-30.0, 30.0)).exp();
        match kind {
            OutputKind::DpNed | OutputKind::DpHeading => [s(0), s(1), s(2)],
            OutputKind::DistDown => [s(0), 0.0, s(1)],
        }
    }

    /// Maps raw output components to a prediction in [`Regressor::output_frame`].
    pub fn to_prediction(kind: OutputKind, raw: &[f32]) -> Prediction {
        let dp_m = match kind {
            OutputKind::DpNed | OutputKind::DpHeading => {
                [raw[0] as f64, raw[1] as f64, raw[2] as f64]
            }
            OutputKind::DistDown => [raw[0] as f64, 0.0, raw[1] as f64],
        };
        Prediction {
            dp_m,
            sigma_m: None,
        }
    }
}

/// Normalises the channels `idx` of a canonical window (6 × len, SI; `6·S × len` for a
/// model stacking `S` IMUs) into `dst`, one input tensor's data (`(x − mean) / std` per
/// channel, in `idx` order; stacked: `idx` of IMU 1, then of IMU 2, …).
fn normalize_into(meta: &ModelMeta, idx: &[usize], x_6xlen: &[f32], dst: &mut [f32]) {
    let len = meta.input_len();
    let rows = (0..meta.imus()).flat_map(|j| idx.iter().map(move |&c| 6 * j + c));
    for (c, d) in rows.zip(dst.chunks_exact_mut(len)) {
        let (m, s) = (meta.norm_mean[c], meta.norm_std[c]);
        for (d, v) in d.iter_mut().zip(&x_6xlen[c * len..(c + 1) * len]) {
            *d = (v - m) / s;
        }
    }
}

/// The model's input tensors for a canonical window (6 × len, SI, not normalised), built
/// fresh: what [`TractRegressor::run_raw`] writes into its reused tensors, for feeding a plan
/// directly (profiles, plan tests).
pub fn plan_inputs(meta: &ModelMeta, x_6xlen: &[f32]) -> TractResult<TVec<TValue>> {
    let len = meta.input_len();
    let nc = meta.canonical_channels();
    if x_6xlen.len() != nc * len {
        return Err(TractError::msg(format!(
            "window has {} values, expected {nc} × {len}",
            x_6xlen.len(),
        )));
    }
    let idx = meta.input_channel_indices().map_err(TractError::msg)?;
    meta.inputs
        .iter()
        .zip(&idx)
        .map(|(spec, ch)| {
            let mut v = vec![0f32; ch.len() * meta.imus() * len];
            normalize_into(meta, ch, x_6xlen, &mut v);
            Ok(Tensor::from_shape(&spec.shape, &v)?.into())
        })
        .collect()
}

/// Converts an engine window to the canonical 6 × len channel-major layout.
pub fn window_to_channels(w: &ImuWindow) -> Vec<f32> {
    let mut x = Vec::new();
    window_to_channels_into(w, &mut x);
    x
}

/// [`window_to_channels`] into a reused buffer.
pub fn window_to_channels_into(w: &ImuWindow, x: &mut Vec<f32>) {
    let n = w.len();
    x.clear();
    x.resize(6 * n, 0.0);
    for k in 0..n {
        for c in 0..3 {
            x[c * n + k] = w.acc_frd_mps2[k][c];
            x[(c + 3) * n + k] = w.gyro_frd_rps[k][c];
        }
    }
}

impl Regressor for TractRegressor {
    fn spec(&self) -> WindowSpec {
        self.meta.window_spec()
    }

    fn output_frame(&self) -> OutputFrame {
        self.meta.output.frame()
    }

    fn predict(&mut self, window: &ImuWindow) -> Result<Prediction, RegressorError> {
        if self.meta.context > 1 || self.meta.imus() > 1 {
            // the engine hands one window of one IMU; a context model needs its predecessors
            // too, a stacked model the other IMUs
            return Err(RegressorError::Backend(format!(
                "{}: {}",
                self.path.display(),
                if self.meta.context > 1 {
                    CONTEXT_NOT_IN_ENGINE
                } else {
                    STACK_NOT_IN_ENGINE
                }
            )));
        }
        if window.len() != self.meta.window || window.gyro_frd_rps.len() != window.len() {
            return Err(RegressorError::WrongLength {
                expected: self.meta.window,
                got: window.len(),
            });
        }
        let mut x = std::mem::take(&mut self.channels);
        window_to_channels_into(window, &mut x);
        let raw = self.run_raw_both(&x);
        self.channels = x;
        let (raw, lv) = raw?;
        let mut p = Self::to_prediction(self.meta.output, &raw);
        // the optional second output: the model's own σ, which the engine adds to the
        // window's σ (`engine::nav`, the same path as a seed ensemble's spread)
        p.sigma_m = lv.map(|lv| Self::sigma_from_log_var(self.meta.output, &lv));
        Ok(p)
    }

    fn input_stats(&self) -> Option<crate::engine::ood::InputStats> {
        // the sidecar's normalisation is the training inputs' per-sample mean and σ, in the
        // canonical order (acc x, y, z, gyro x, y, z; checked when the sidecar was read)
        let (m, s) = (&self.meta.norm_mean, &self.meta.norm_std);
        (m.len() == 6 && s.len() == 6).then(|| crate::engine::ood::InputStats {
            mean: std::array::from_fn(|k| f64::from(m[k])),
            std: std::array::from_fn(|k| f64::from(s[k])),
        })
    }

    fn trained_on(&self) -> Option<crate::engine::model_fit::TrainedOn> {
        Some(crate::engine::model_fit::TrainedOn {
            imu: self.meta.imu.clone(),
            dataset: self.meta.dataset.clone(),
            rate_hz: self.meta.rate_hz,
        })
    }
}
