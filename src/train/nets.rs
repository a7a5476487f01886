//! The three networks in burn: SH-QuadPosNet, MH-QuadPosNet and the QuadNet baseline.
//!
//! The paper gives the layer types but not their sizes; the sizes here are our choice (see
//! [`ConvPlan`] and `models/README.md`). LeakyReLU(0.01) is written as `relu(x) − 0.01·relu(−x)`
//! because burn-onnx 0.22 cannot export a LeakyRelu node; the two are identical functions.

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{Dropout, DropoutConfig, Initializer, Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// LeakyReLU slope for negative inputs.
pub const LEAKY_ALPHA: f64 = 0.01;
/// Dropout probability after each hidden fully connected layer.
pub const DROPOUT: f64 = 0.2;
/// Hidden fully connected widths.
pub const FC: [usize; 2] = [128, 64];

/// LeakyReLU(0.01) in exportable form.
pub fn leaky<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    relu(x.clone()) - relu(x.neg()).mul_scalar(LEAKY_ALPHA)
}

/// Channels, kernels and strides of a stack of Conv1d layers (valid padding).
#[derive(Debug, Clone, PartialEq)]
pub struct ConvPlan {
    pub channels: Vec<usize>,
    pub kernels: Vec<usize>,
    pub strides: Vec<usize>,
}

impl ConvPlan {
    /// The six-layer QuadPosNet stack: 32-32-64-64-128-64 channels, kernels 5-5-5-5-3-3,
    /// strides 1-2-1-2-1-2 (120 samples → 10, 100 → 8).
    pub fn quadposnet() -> Self {
        ConvPlan {
            channels: vec![32, 32, 64, 64, 128, 64],
            kernels: vec![5, 5, 5, 5, 3, 3],
            strides: vec![1, 2, 1, 2, 1, 2],
        }
    }
    /// The five-layer QuadNet stack: 32-32-64-64-64, kernels 5-5-5-5-3, strides 1-2-1-2-2.
    pub fn quadnet() -> Self {
        ConvPlan {
            channels: vec![32, 32, 64, 64, 64],
            kernels: vec![5, 5, 5, 5, 3],
            strides: vec![1, 2, 1, 2, 2],
        }
    }
    /// Output length for an input of `len` samples.
    pub fn out_len(&self, mut len: usize) -> usize {
        for (k, s) in self.kernels.iter().zip(&self.strides) {
            len = (len.saturating_sub(*k)) / s + 1;
        }
        len
    }
    /// Flattened feature count after the stack.
    pub fn features(&self, len: usize) -> usize {
        self.out_len(len) * self.channels.last().copied().unwrap_or(0)
    }
}

/// A stack of Conv1d + LeakyReLU.
#[derive(Module, Debug)]
pub struct ConvHead {
    pub convs: Vec<Conv1d>,
}

impl ConvHead {
    pub fn new(c_in: usize, plan: &ConvPlan, device: &Device) -> Self {
        let mut convs = Vec::new();
        let mut c = c_in;
        for ((&co, &k), &s) in plan.channels.iter().zip(&plan.kernels).zip(&plan.strides) {
            convs.push(Conv1dConfig::new(c, co, k).with_stride(s).init(device));
            c = co;
        }
        ConvHead { convs }
    }
    /// `[B, C, n]` → `[B, features]`.
    pub fn forward(&self, mut x: Tensor<3>) -> Tensor<2> {
        for c in &self.convs {
            x = leaky(c.forward(x));
        }
        x.flatten(1, 2)
    }
}

/// Two hidden FC layers (LeakyReLU + dropout) and a linear output layer; optionally a second
/// linear layer on the same hidden features that predicts the log-variance of each output
/// (the learned-uncertainty head, trained with Gaussian NLL, see `train::fit`).
#[derive(Module, Debug)]
pub struct FcHead {
    pub fc1: Linear,
    pub fc2: Linear,
    pub out: Linear,
    pub dropout: Dropout,
    /// Log-variance head (ln m²), `None` for a plain MSE network.
    pub log_var: Option<Linear>,
}

impl FcHead {
    pub fn new(features: usize, outputs: usize, device: &Device) -> Self {
        FcHead {
            fc1: LinearConfig::new(features, FC[0]).init(device),
            fc2: LinearConfig::new(FC[0], FC[1]).init(device),
            out: LinearConfig::new(FC[1], outputs).init(device),
            dropout: DropoutConfig::new(DROPOUT).init(),
            log_var: None,
        }
    }
    /// Adds the log-variance head, initialised to zero (σ = 1 m to start; it draws nothing
    /// from the seeded generator). Its input and the residual it is fitted to are detached,
    /// so the Δp part trains on the MSE gradient alone. (Trainings are not bit-reproducible
    /// on this backend, so a head model's Δp is a fresh seed of the same recipe, not a copy.)
    pub fn add_log_var(&mut self, device: &Device) {
        let outputs = self.out.weight.val().dims()[1];
        self.log_var = Some(
            LinearConfig::new(FC[1], outputs)
                .with_initializer(Initializer::Zeros)
                .init(device),
        );
    }
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.forward_both(x, false).0
    }
    /// Output and, with the head, log-variance. `detach`: the log-variance sees the hidden
    /// features without passing gradient into them, so the mean's fit is the MSE fit.
    pub fn forward_both(&self, x: Tensor<2>, detach: bool) -> (Tensor<2>, Option<Tensor<2>>) {
        let h = self.dropout.forward(leaky(self.fc1.forward(x)));
        let h = self.dropout.forward(leaky(self.fc2.forward(h)));
        let lv = self.log_var.as_ref().map(|l| {
            if detach {
                l.forward(h.clone().detach())
            } else {
                l.forward(h.clone())
            }
        });
        (self.out.forward(h), lv)
    }
}

/// SH-QuadPosNet: one head over the six channels `[B, 6, n]`.
#[derive(Module, Debug)]
pub struct ShNet {
    pub conv: ConvHead,
    pub fc: FcHead,
}

impl ShNet {
    pub fn new(window: usize, outputs: usize, device: &Device) -> Self {
        let plan = ConvPlan::quadposnet();
        ShNet {
            conv: ConvHead::new(6, &plan, device),
            fc: FcHead::new(plan.features(window), outputs, device),
        }
    }
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        self.fc.forward(self.conv.forward(x))
    }
    /// Export form of a network with the log-variance head: (Δp, log-variance).
    pub fn forward_nll(&self, x: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
        split_both(self.fc.forward_both(self.conv.forward(x), false))
    }
}

/// (output, log-variance) of a head that has the log-variance layer (zeros otherwise, never
/// exported).
fn split_both(o: (Tensor<2>, Option<Tensor<2>>)) -> (Tensor<2>, Tensor<2>) {
    let lv = o.1.unwrap_or_else(|| o.0.zeros_like());
    (o.0, lv)
}

/// MH-QuadPosNet: an accelerometer head `[B, 3, n]` and a gyroscope head `[B, 3, n]`,
/// concatenated before the FC layers.
#[derive(Module, Debug)]
pub struct MhNet {
    pub acc: ConvHead,
    pub gyro: ConvHead,
    pub fc: FcHead,
}

impl MhNet {
    pub fn new(window: usize, outputs: usize, device: &Device) -> Self {
        Self::stacked(window, 1, outputs, device)
    }
    /// MH over `imus` stacked IMUs (issue 17, `train --imu stack`): the accelerometer head
    /// takes every IMU's specific force (`[B, 3·imus, n]`, IMU 1 x, y, z, IMU 2 x, y, z, …),
    /// the gyroscope head every IMU's angular rate likewise; only their first layers widen.
    pub fn stacked(window: usize, imus: usize, outputs: usize, device: &Device) -> Self {
        let plan = ConvPlan::quadposnet();
        let c = 3 * imus.max(1);
        MhNet {
            acc: ConvHead::new(c, &plan, device),
            gyro: ConvHead::new(c, &plan, device),
            fc: FcHead::new(2 * plan.features(window), outputs, device),
        }
    }
    pub fn forward2(&self, acc: Tensor<3>, gyro: Tensor<3>) -> Tensor<2> {
        self.forward2_both(acc, gyro, false).0
    }
    fn forward2_both(
        &self,
        acc: Tensor<3>,
        gyro: Tensor<3>,
        detach: bool,
    ) -> (Tensor<2>, Option<Tensor<2>>) {
        let h = Tensor::cat(vec![self.acc.forward(acc), self.gyro.forward(gyro)], 1);
        self.fc.forward_both(h, detach)
    }
    /// Export form: a tuple of the two inputs.
    pub fn forward_pair(&self, x: (Tensor<3>, Tensor<3>)) -> Tensor<2> {
        self.forward2(x.0, x.1)
    }
    /// Export form with the log-variance head: (Δp, log-variance).
    pub fn forward_pair_nll(&self, x: (Tensor<3>, Tensor<3>)) -> (Tensor<2>, Tensor<2>) {
        split_both(self.forward2_both(x.0, x.1, false))
    }
    /// `[B, 6, n]` → accelerometer `[B, 3, n]`, gyroscope `[B, 3, n]`; stacked inputs
    /// (`[B, 6·S, n]` in `train::mh_layout` order) split the same way at half.
    fn split6(x: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let [b, c, n] = x.dims();
        let h = c / 2;
        (
            x.clone().slice([0..b, 0..h, 0..n]),
            x.slice([0..b, h..c, 0..n]),
        )
    }
}

/// Width of the per-window features of [`CtxMhNet`] (as the first FC layer of MH).
pub const CTX_WIDTH: usize = 128;

/// MH-QuadPosNet with context (issue 17, `train --context K`): the input is `K` successive
/// windows (`[B, 3, K·n]` accelerometer and gyroscope, the last `n` samples the window whose
/// Δp is predicted). MH's two conv heads run on each window alone, a shared linear layer
/// (+ LeakyReLU, dropout) projects each window's features to [`CTX_WIDTH`], a temporal layer
/// whose kernel spans the `K` windows (a Conv1d of kernel `K` over the window axis, written
/// as the equivalent linear layer on the `K` projected windows side by side, because
/// burn-onnx 0.22 exports no transpose) mixes them into one vector, and MH's FC layers map it
/// to the last window's Δp. Only slices, concatenations and linear layers are added, so the
/// export stays within burn-onnx's operators.
#[derive(Module, Debug)]
pub struct CtxMhNet {
    pub acc: ConvHead,
    pub gyro: ConvHead,
    pub proj: Linear,
    /// `K · CTX_WIDTH → CTX_WIDTH` (its input width says `K`).
    pub mix: Linear,
    pub dropout: Dropout,
    pub fc: FcHead,
}

impl CtxMhNet {
    pub fn new(window: usize, context: usize, outputs: usize, device: &Device) -> Self {
        let plan = ConvPlan::quadposnet();
        CtxMhNet {
            acc: ConvHead::new(3, &plan, device),
            gyro: ConvHead::new(3, &plan, device),
            proj: LinearConfig::new(2 * plan.features(window), CTX_WIDTH).init(device),
            mix: LinearConfig::new(context.max(1) * CTX_WIDTH, CTX_WIDTH).init(device),
            dropout: DropoutConfig::new(DROPOUT).init(),
            fc: FcHead::new(CTX_WIDTH, outputs, device),
        }
    }
    /// Windows of context the network takes (`K`).
    pub fn context(&self) -> usize {
        self.mix.weight.val().dims()[0] / CTX_WIDTH
    }
    /// `[B, 3, K·n]` → `[K·B, 3, n]`: window `j` of every sample in rows `j·B..(j+1)·B`.
    fn per_window(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, c, l] = x.dims();
        let k = self.context();
        let n = l / k;
        Tensor::cat(
            (0..k)
                .map(|j| x.clone().slice([0..b, 0..c, j * n..(j + 1) * n]))
                .collect(),
            0,
        )
    }
    fn forward2_both(
        &self,
        acc: Tensor<3>,
        gyro: Tensor<3>,
        detach: bool,
    ) -> (Tensor<2>, Option<Tensor<2>>) {
        let b = acc.dims()[0];
        let k = self.context();
        let f = Tensor::cat(
            vec![
                self.acc.forward(self.per_window(acc)),
                self.gyro.forward(self.per_window(gyro)),
            ],
            1,
        );
        let h = self.dropout.forward(leaky(self.proj.forward(f)));
        // [K·B, W] → [B, K·W]: each sample's K windows side by side, in time order
        let h = Tensor::cat(
            (0..k)
                .map(|j| h.clone().slice([j * b..(j + 1) * b, 0..CTX_WIDTH]))
                .collect(),
            1,
        );
        let h = self.dropout.forward(leaky(self.mix.forward(h)));
        self.fc.forward_both(h, detach)
    }
    /// Export form: a tuple of the two inputs.
    pub fn forward_pair(&self, x: (Tensor<3>, Tensor<3>)) -> Tensor<2> {
        self.forward2_both(x.0, x.1, false).0
    }
    /// Export form with the log-variance head: (Δp, log-variance).
    pub fn forward_pair_nll(&self, x: (Tensor<3>, Tensor<3>)) -> (Tensor<2>, Tensor<2>) {
        split_both(self.forward2_both(x.0, x.1, false))
    }
}

/// QuadNet baseline: five Conv1d over `[B, 6, n]`, FC layers, output (distance along the
/// heading, change of down).
#[derive(Module, Debug)]
pub struct QuadNet {
    pub conv: ConvHead,
    pub fc: FcHead,
}

impl QuadNet {
    pub fn new(window: usize, device: &Device) -> Self {
        let plan = ConvPlan::quadnet();
        QuadNet {
            conv: ConvHead::new(6, &plan, device),
            fc: FcHead::new(plan.features(window), 2, device),
        }
    }
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        self.fc.forward(self.conv.forward(x))
    }
    /// Export form with the log-variance head: (output, log-variance).
    pub fn forward_nll(&self, x: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
        split_both(self.fc.forward_both(self.conv.forward(x), false))
    }
}

/// What the training loop needs from a network.
pub trait PosNet: Module + Clone + Sized {
    /// `[B, 6, n]` normalised input → `[B, outputs]`.
    fn forward6(&self, x: Tensor<3>) -> Tensor<2> {
        self.forward6_both(x, false).0
    }
    /// Output and, when the network has the head, log-variance (`detach`: see
    /// [`FcHead::forward_both`]).
    fn forward6_both(&self, x: Tensor<3>, detach: bool) -> (Tensor<2>, Option<Tensor<2>>);
    /// The FC head (to add or recalibrate the log-variance layer).
    fn fc_mut(&mut self) -> &mut FcHead;
}

impl PosNet for ShNet {
    fn forward6_both(&self, x: Tensor<3>, detach: bool) -> (Tensor<2>, Option<Tensor<2>>) {
        self.fc.forward_both(self.conv.forward(x), detach)
    }
    fn fc_mut(&mut self) -> &mut FcHead {
        &mut self.fc
    }
}

impl PosNet for QuadNet {
    fn forward6_both(&self, x: Tensor<3>, detach: bool) -> (Tensor<2>, Option<Tensor<2>>) {
        self.fc.forward_both(self.conv.forward(x), detach)
    }
    fn fc_mut(&mut self) -> &mut FcHead {
        &mut self.fc
    }
}

impl PosNet for CtxMhNet {
    fn forward6_both(&self, x: Tensor<3>, detach: bool) -> (Tensor<2>, Option<Tensor<2>>) {
        let (acc, gyro) = MhNet::split6(x);
        self.forward2_both(acc, gyro, detach)
    }
    fn fc_mut(&mut self) -> &mut FcHead {
        &mut self.fc
    }
}

impl PosNet for MhNet {
    fn forward6_both(&self, x: Tensor<3>, detach: bool) -> (Tensor<2>, Option<Tensor<2>>) {
        let (acc, gyro) = Self::split6(x);
        self.forward2_both(acc, gyro, detach)
    }
    fn fc_mut(&mut self) -> &mut FcHead {
        &mut self.fc
    }
}
