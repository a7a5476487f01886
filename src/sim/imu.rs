//! Synthetic IMU: specific force and body rates (FRD) with white noise, bias random walk and ArduPilot's 2-pole 20 Hz low-pass, and the one place where sim IMU values become MAVLink units.
//!
//! ArduPilot's RAW_IMU is the calibrated, filtered IMU0 sample at send time, scaled to milli-g
//! (`acc · 1000 / GRAVITY_MSS`) and mrad/s, int16 (`mavlink-autopilots-peers.md` §0.3);
//! HIGHRES_IMU (PX4) carries m/s² and rad/s as f32. [`to_raw_imu`] and [`to_highres_imu`] are
//! those conversions; nothing else in the simulator scales IMU values.

use super::rng::SimRng;
use mavlink::dialects::ardupilotmega::{HighresImuUpdatedFlags, HIGHRES_IMU_DATA, RAW_IMU_DATA};

/// Standard gravity used for milli-g, m/s².
pub const GRAVITY_MPS2: f64 = crate::engine::geo::STANDARD_GRAVITY_MPS2;

/// Noise and bias of the synthetic IMU (defaults: a typical MEMS IMU in a Pixhawk).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    /// White accelerometer noise density, m/s²/√Hz.
    pub acc_noise_density: f64,
    /// White gyro noise density, rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Accelerometer bias random walk, m/s² per √s.
    pub acc_bias_walk: f64,
    /// Gyro bias random walk, rad/s per √s.
    pub gyro_bias_walk: f64,
    /// Initial accelerometer bias, 1σ per axis, m/s².
    pub acc_bias_init_sigma: f64,
    /// Initial gyro bias, 1σ per axis, rad/s.
    pub gyro_bias_init_sigma: f64,
}

impl Default for ImuNoise {
    fn default() -> Self {
        Self {
            acc_noise_density: 0.002,
            gyro_noise_density: 0.0002,
            acc_bias_walk: 0.0005,
            gyro_bias_walk: 0.00005,
            acc_bias_init_sigma: 0.03,
            gyro_bias_init_sigma: 0.001,
        }
    }
}

impl ImuNoise {
    /// No noise and no bias (for tests that need exact values).
    pub fn none() -> Self {
        Self {
            acc_noise_density: 0.0,
            gyro_noise_density: 0.0,
            acc_bias_walk: 0.0,
            gyro_bias_walk: 0.0,
            acc_bias_init_sigma: 0.0,
            gyro_bias_init_sigma: 0.0,
        }
    }
}

/// ArduPilot's `LowPassFilter2p` (2-pole Butterworth biquad), one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass2p {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
    d1: f64,
    d2: f64,
    primed: bool,
}

impl LowPass2p {
    /// A filter with cutoff `cutoff_hz` at `sample_hz`; a cutoff ≤ 0 or ≥ Nyquist passes through.
    pub fn new(sample_hz: f64, cutoff_hz: f64) -> Self {
        if !(cutoff_hz > 0.0 && cutoff_hz < sample_hz / 2.0) {
            return Self {
                b0: 1.0,
                b1: 0.0,
                b2: 0.0,
                a1: 0.0,
                a2: 0.0,
                d1: 0.0,
                d2: 0.0,
                primed: true,
            };
        }
        let fr = sample_hz / cutoff_hz;
        let ohm = (std::f64::consts::PI / fr).tan();
        let cos = (std::f64::consts::PI / 4.0).cos();
        let c = 1.0 + 2.0 * cos * ohm + ohm * ohm;
        let b0 = ohm * ohm / c;
        Self {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (ohm * ohm - 1.0) / c,
            a2: (1.0 - 2.0 * cos * ohm + ohm * ohm) / c,
            d1: 0.0,
            d2: 0.0,
            primed: false,
        }
    }

    /// Filter one sample. The first sample primes the state (no start-up transient).
    pub fn apply(&mut self, x: f64) -> f64 {
        if !self.primed {
            // steady state for a constant input: d = x / (1 + a1 + a2), output = x (DC gain 1)
            let d = x / (1.0 + self.a1 + self.a2);
            self.d1 = d;
            self.d2 = d;
            self.primed = true;
        }
        let d0 = x - self.d1 * self.a1 - self.d2 * self.a2;
        let y = d0 * self.b0 + self.d1 * self.b1 + self.d2 * self.b2;
        self.d2 = self.d1;
        self.d1 = d0;
        y
    }
}

/// One IMU reading in SI units, body FRD.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuReading {
    /// Sensor time since boot, µs.
    pub t_us: u64,
    /// Specific force, m/s², body FRD (at rest and level, z ≈ −9.81).
    pub acc_frd_mps2: [f64; 3],
    /// Angular rate, rad/s, body FRD.
    pub gyro_frd_rps: [f64; 3],
}

/// The IMU model: sampled at a fixed rate, noisy, biased, filtered.
#[derive(Debug, Clone)]
pub struct ImuModel {
    noise: ImuNoise,
    sample_hz: f64,
    rng: SimRng,
    acc_bias: [f64; 3],
    gyro_bias: [f64; 3],
    acc_lpf: [LowPass2p; 3],
    gyro_lpf: [LowPass2p; 3],
    last: ImuReading,
}

impl ImuModel {
    /// An IMU sampled at `sample_hz`, filtered at `lpf_hz` (0 = off; ArduPilot default 20).
    pub fn new(noise: ImuNoise, sample_hz: f64, lpf_hz: f64, mut rng: SimRng) -> Self {
        let acc_bias = rng.normal3(noise.acc_bias_init_sigma);
        let gyro_bias = rng.normal3(noise.gyro_bias_init_sigma);
        let f = LowPass2p::new(sample_hz, lpf_hz);
        Self {
            noise,
            sample_hz,
            rng,
            acc_bias,
            gyro_bias,
            acc_lpf: [f; 3],
            gyro_lpf: [f; 3],
            last: ImuReading::default(),
        }
    }

    /// Sample the true specific force and rates at `t_us`; returns the filtered reading.
    pub fn sample(
        &mut self,
        t_us: u64,
        true_acc_frd_mps2: [f64; 3],
        true_gyro_frd_rps: [f64; 3],
    ) -> ImuReading {
        let dt = 1.0 / self.sample_hz;
        let sa = self.noise.acc_noise_density * self.sample_hz.sqrt();
        let sg = self.noise.gyro_noise_density * self.sample_hz.sqrt();
        let mut acc = [0.0; 3];
        let mut gyro = [0.0; 3];
        for i in 0..3 {
            self.acc_bias[i] += self.rng.normal() * self.noise.acc_bias_walk * dt.sqrt();
            self.gyro_bias[i] += self.rng.normal() * self.noise.gyro_bias_walk * dt.sqrt();
            let a = true_acc_frd_mps2[i] + self.acc_bias[i] + self.rng.normal() * sa;
            let g = true_gyro_frd_rps[i] + self.gyro_bias[i] + self.rng.normal() * sg;
            acc[i] = self.acc_lpf[i].apply(a);
            gyro[i] = self.gyro_lpf[i].apply(g);
        }
        self.last = ImuReading {
            t_us,
            acc_frd_mps2: acc,
            gyro_frd_rps: gyro,
        };
        self.last
    }

    /// The latest filtered reading (what ArduPilot sends at stream time).
    pub fn last(&self) -> ImuReading {
        self.last
    }
}

/// m/s² → milli-g, rounded and saturated to int16.
pub fn mps2_to_mg(v: f64) -> i16 {
    sat_i16(v * 1000.0 / GRAVITY_MPS2)
}

/// rad/s → mrad/s, rounded and saturated to int16.
pub fn rps_to_mrad(v: f64) -> i16 {
    sat_i16(v * 1000.0)
}

fn sat_i16(x: f64) -> i16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
    }
}

/// ArduPilot RAW_IMU from a reading: mG and mrad/s, `time_usec` since boot, `id` 0.
pub fn to_raw_imu(r: &ImuReading) -> RAW_IMU_DATA {
    RAW_IMU_DATA {
        time_usec: r.t_us,
        xacc: mps2_to_mg(r.acc_frd_mps2[0]),
        yacc: mps2_to_mg(r.acc_frd_mps2[1]),
        zacc: mps2_to_mg(r.acc_frd_mps2[2]),
        xgyro: rps_to_mrad(r.gyro_frd_rps[0]),
        ygyro: rps_to_mrad(r.gyro_frd_rps[1]),
        zgyro: rps_to_mrad(r.gyro_frd_rps[2]),
        xmag: 0,
        ymag: 0,
        zmag: 0,
        id: 0,
        temperature: 4500,
    }
}

/// PX4 HIGHRES_IMU from a reading: m/s² and rad/s, accel+gyro+temperature bits set.
pub fn to_highres_imu(r: &ImuReading) -> HIGHRES_IMU_DATA {
    HIGHRES_IMU_DATA {
        time_usec: r.t_us,
        xacc: r.acc_frd_mps2[0] as f32,
        yacc: r.acc_frd_mps2[1] as f32,
        zacc: r.acc_frd_mps2[2] as f32,
        xgyro: r.gyro_frd_rps[0] as f32,
        ygyro: r.gyro_frd_rps[1] as f32,
        zgyro: r.gyro_frd_rps[2] as f32,
        temperature: 45.0,
        fields_updated: HighresImuUpdatedFlags::from_bits_truncate(0x103F),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::types::Input;
    use crate::mav::decode::{decode, Addressing};
    use mavlink::dialects::ardupilotmega::MavMessage;

    #[test]
    fn filter_passes_dc_and_attenuates_above_cutoff() {
        let mut f = LowPass2p::new(400.0, 20.0);
        let mut y = 0.0;
        for _ in 0..400 {
            y = f.apply(-9.8);
        }
        assert!((y + 9.8).abs() < 1e-9, "{y}");
        // 80 Hz sine: a 2-pole Butterworth at 20 Hz passes about (20/80)² = 1/16
        let mut f = LowPass2p::new(400.0, 20.0);
        let mut peak: f64 = 0.0;
        for k in 0..800 {
            let x = (2.0 * std::f64::consts::PI * 80.0 * k as f64 / 400.0).sin();
            let y = f.apply(x);
            if k > 400 {
                peak = peak.max(y.abs());
            }
        }
        assert!(peak < 0.1, "{peak}");
        // a 2 Hz sine passes almost unchanged
        let mut f = LowPass2p::new(400.0, 20.0);
        let mut peak: f64 = 0.0;
        for k in 0..800 {
            let x = (2.0 * std::f64::consts::PI * 2.0 * k as f64 / 400.0).sin();
            if k > 400 {
                peak = peak.max(f.apply(x).abs());
            } else {
                f.apply(x);
            }
        }
        assert!((peak - 1.0).abs() < 0.02, "{peak}");
    }

    #[test]
    fn raw_imu_units_round_trip_through_the_daemon_decoder() {
        let r = ImuReading {
            t_us: 1_234_567,
            acc_frd_mps2: [0.5, -1.0, -GRAVITY_MPS2],
            gyro_frd_rps: [0.1, -0.25, 1.5],
        };
        let raw = to_raw_imu(&r);
        assert_eq!(raw.zacc, -1000);
        assert_eq!(raw.xgyro, 100);
        assert_eq!(raw.zgyro, 1500);
        let a = Addressing {
            vehicle_system_id: 1,
            vehicle_component_id: 1,
            our_system_id: 1,
            our_component_id: 197,
        };
        let Ok(Input::Imu(s)) = decode(&a, 1, 1, &MavMessage::RAW_IMU(raw)) else {
            panic!()
        };
        for i in 0..3 {
            assert!((s.acc_frd_mps2[i] - r.acc_frd_mps2[i]).abs() < 0.005);
            assert!((s.gyro_frd_rps[i] - r.gyro_frd_rps[i]).abs() < 0.0006);
        }
        let Ok(Input::Imu(h)) = decode(&a, 1, 1, &MavMessage::HIGHRES_IMU(to_highres_imu(&r)))
        else {
            panic!()
        };
        assert!((h.gyro_frd_rps[2] - 1.5).abs() < 1e-6);
        assert_eq!(mps2_to_mg(1e9), i16::MAX);
        assert_eq!(rps_to_mrad(f64::NAN), 0);
    }

    #[test]
    fn noise_is_seeded_and_bias_is_bounded() {
        let mk = || ImuModel::new(ImuNoise::default(), 400.0, 20.0, SimRng::new(3));
        let (mut a, mut b) = (mk(), mk());
        let mut sum = [0.0; 3];
        let n = 4000;
        for k in 0..n {
            let ra = a.sample(k * 2500, [0.0, 0.0, -GRAVITY_MPS2], [0.0; 3]);
            let rb = b.sample(k * 2500, [0.0, 0.0, -GRAVITY_MPS2], [0.0; 3]);
            assert_eq!(ra, rb);
            for (s, a) in sum.iter_mut().zip(ra.acc_frd_mps2) {
                *s += a;
            }
        }
        assert!((sum[2] / n as f64 + GRAVITY_MPS2).abs() < 0.2);
    }
}
