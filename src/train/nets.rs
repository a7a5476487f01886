//! The three networks in burn: SH-QuadPosNet, MH-QuadPosNet and the QuadNet baseline.
//!
//! The paper gives the layer types but not their sizes; the sizes here are our choice (see
//! [`ConvPlan`] and `models/README.md`). LeakyReLU(0.01) is written as `relu(x) − 0.01·relu(−x)`
//! because burn-onnx 0.22 cannot export a LeakyRelu node; the two are identical functions.

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig};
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

/// Two hidden FC layers (LeakyReLU + dropout) and a linear output layer.
#[derive(Module, Debug)]
pub struct FcHead {
    pub fc1: Linear,
    pub fc2: Linear,
    pub out: Linear,
    pub dropout: Dropout,
}

impl FcHead {
    pub fn new(features: usize, outputs: usize, device: &Device) -> Self {
        FcHead {
            fc1: LinearConfig::new(features, FC[0]).init(device),
            fc2: LinearConfig::new(FC[0], FC[1]).init(device),
            out: LinearConfig::new(FC[1], outputs).init(device),
            dropout: DropoutConfig::new(DROPOUT).init(),
        }
    }
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let h = self.dropout.forward(leaky(self.fc1.forward(x)));
        let h = self.dropout.forward(leaky(self.fc2.forward(h)));
        self.out.forward(h)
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
        let plan = ConvPlan::quadposnet();
        MhNet {
            acc: ConvHead::new(3, &plan, device),
            gyro: ConvHead::new(3, &plan, device),
            fc: FcHead::new(2 * plan.features(window), outputs, device),
        }
    }
    pub fn forward2(&self, acc: Tensor<3>, gyro: Tensor<3>) -> Tensor<2> {
        let h = Tensor::cat(vec![self.acc.forward(acc), self.gyro.forward(gyro)], 1);
        self.fc.forward(h)
    }
    /// Export form: a tuple of the two inputs.
    pub fn forward_pair(&self, x: (Tensor<3>, Tensor<3>)) -> Tensor<2> {
        self.forward2(x.0, x.1)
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
}

/// What the training loop needs from a network.
pub trait PosNet: Module + Clone + Sized {
    /// `[B, 6, n]` normalised input → `[B, outputs]`.
    fn forward6(&self, x: Tensor<3>) -> Tensor<2>;
}

impl PosNet for ShNet {
    fn forward6(&self, x: Tensor<3>) -> Tensor<2> {
        self.forward(x)
    }
}

impl PosNet for QuadNet {
    fn forward6(&self, x: Tensor<3>) -> Tensor<2> {
        self.forward(x)
    }
}

impl PosNet for MhNet {
    fn forward6(&self, x: Tensor<3>) -> Tensor<2> {
        let [b, _, n] = x.dims();
        let acc = x.clone().slice([0..b, 0..3, 0..n]);
        let gyro = x.slice([0..b, 3..6, 0..n]);
        self.forward2(acc, gyro)
    }
}
