//! Cutting trajectories into fixed-length IMU windows labelled with their change of position.
//!
//! A window of `len` samples starting at sample `s` covers the time from `t(s)` to
//! `t(s) + len / rate`; its label is `p(s + len) − p(s)` (GT already interpolated to the
//! sample grid by the loaders), so consecutive windows of a stride-`len` cut chain exactly.

use super::Trajectory;

/// Input channels of every model, in this order: specific force x, y, z (m/s², body FRD)
/// then angular rate x, y, z (rad/s, body FRD).
pub const CHANNELS: [&str; 6] = [
    "acc_x_mps2",
    "acc_y_mps2",
    "acc_z_mps2",
    "gyro_x_rps",
    "gyro_y_rps",
    "gyro_z_rps",
];

/// Windows cut from one or more trajectories, channel-major per window.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Windows {
    /// Samples per window.
    pub len: usize,
    /// IMUs stacked per window (issue 17, [`make_stacked_windows`]); 0 or 1: one IMU.
    pub imus: usize,
    /// `count × 6·imus × len` values: for each window, channel `c` sample `k` at
    /// `(w·6·imus + c)·len + k`; with several IMUs, IMU `j`'s six canonical channels are
    /// channels `6j..6j + 6` (each IMU's canonical window, one after the other).
    pub x: Vec<f32>,
    /// Change of GT position over each window, m, NED.
    pub dp_ned_m: Vec<[f32; 3]>,
    /// The vehicle's own heading at each window start (see [`Trajectory::yaw_imu_rad`]).
    pub yaw0_rad: Vec<f64>,
    /// Index of the trajectory (in the order given to [`make_windows`]) of each window.
    pub traj: Vec<usize>,
    /// First sample of each window within its trajectory.
    pub start: Vec<usize>,
}

impl Windows {
    /// Number of windows.
    pub fn count(&self) -> usize {
        self.dp_ned_m.len()
    }
    /// Channels per window: 6 per stacked IMU.
    pub fn channels(&self) -> usize {
        6 * self.imus.max(1)
    }
    /// The `6·imus × len` input of window `w`.
    pub fn input(&self, w: usize) -> &[f32] {
        let m = self.channels() * self.len;
        &self.x[w * m..(w + 1) * m]
    }
    /// Appends all windows of `other` (same length), renumbering trajectories after ours.
    pub fn extend(&mut self, other: Windows) {
        if self.count() == 0 {
            self.len = other.len;
            self.imus = other.imus;
        }
        let base = self.traj.iter().max().map_or(0, |m| m + 1);
        self.x.extend(other.x);
        self.dp_ned_m.extend(other.dp_ned_m);
        self.yaw0_rad.extend(other.yaw0_rad);
        self.traj.extend(other.traj.into_iter().map(|t| t + base));
        self.start.extend(other.start);
    }
}

/// Cuts every trajectory into windows of `len` samples every `stride` samples.
pub fn make_windows(trajs: &[&Trajectory], len: usize, stride: usize) -> Windows {
    let mut out = Windows {
        len,
        ..Default::default()
    };
    if len == 0 || stride == 0 {
        return out;
    }
    for (ti, t) in trajs.iter().enumerate() {
        let n = t.len();
        let mut s = 0;
        while s + len < n {
            for c in 0..6 {
                for k in 0..len {
                    let v = if c < 3 {
                        t.acc_frd_mps2[s + k][c]
                    } else {
                        t.gyro_frd_rps[s + k][c - 3]
                    };
                    out.x.push(v);
                }
            }
            let (a, b) = (t.pos_ned_m[s], t.pos_ned_m[s + len]);
            out.dp_ned_m.push([
                (b[0] - a[0]) as f32,
                (b[1] - a[1]) as f32,
                (b[2] - a[2]) as f32,
            ]);
            out.yaw0_rad.push(t.yaw_imu_rad[s]);
            out.traj.push(ti);
            out.start.push(s);
            s += stride;
        }
    }
    out
}

/// Windows of one flight recorded by several IMUs at once (issue 17, stacked-channel fusion):
/// `imus` are the same run's trajectories, one per IMU, on the same sample grid (row `i` of
/// each is the same instant; the ANSFL loader aligns them by row, see
/// [`crate::dataset::ansfl::load_stacked`]); the first is the reference for the labels and
/// headings. Each window's input is the IMUs' canonical windows one after the other
/// (`6·imus` channels, IMU `j` at channels `6j..6j + 6`), cut where all of them have
/// samples. `imus` empty gives no windows.
pub fn make_stacked_windows(imus: &[&Trajectory], len: usize, stride: usize) -> Windows {
    let Some(first) = imus.first() else {
        return Windows {
            len,
            ..Default::default()
        };
    };
    let per: Vec<Windows> = imus
        .iter()
        .map(|t| make_windows(&[t], len, stride))
        .collect();
    // the same start samples in every IMU (same grid, same stride): keep the common ones
    let count = per.iter().map(Windows::count).min().unwrap_or(0);
    let mut out = make_windows(&[first], len, stride);
    out.imus = imus.len();
    out.dp_ned_m.truncate(count);
    out.yaw0_rad.truncate(count);
    out.traj.truncate(count);
    out.start.truncate(count);
    out.x = Vec::with_capacity(count * 6 * imus.len() * len);
    for i in 0..count {
        for w in &per {
            out.x.extend_from_slice(w.input(i));
        }
    }
    out
}

/// The windows `w` (cut from `trajs` by [`make_windows`]) with their context (issue 17):
/// each input becomes the `k · len` samples ending where the window ends (the window and the
/// `k − 1` windows' worth before it), channel-major as before; samples before the
/// trajectory's start are `pad` (per channel, SI: the model's normalisation mean). Labels,
/// headings and starts are unchanged; `len` becomes `k · len`.
pub fn with_context(trajs: &[&Trajectory], w: &Windows, k: usize, pad: &[f32; 6]) -> Windows {
    let n = w.len;
    let m = k.max(1) * n;
    let mut x = Vec::with_capacity(w.count() * 6 * m);
    for (&ti, &s) in w.traj.iter().zip(&w.start) {
        let t = trajs[ti];
        // first sample of the context, relative to the trajectory (may be negative)
        let first = s as isize + n as isize - m as isize;
        for (c, &p) in pad.iter().enumerate() {
            for j in 0..m {
                let i = first + j as isize;
                x.push(if i < 0 {
                    p
                } else if c < 3 {
                    t.acc_frd_mps2[i as usize][c]
                } else {
                    t.gyro_frd_rps[i as usize][c - 3]
                });
            }
        }
    }
    Windows {
        len: m,
        x,
        ..w.clone()
    }
}

/// Rotates a NED change of position into the heading frame (level, x along `yaw_rad`,
/// y to the right, z down).
pub fn ned_to_heading(dp_ned: [f64; 3], yaw_rad: f64) -> [f64; 3] {
    let (s, c) = yaw_rad.sin_cos();
    [
        c * dp_ned[0] + s * dp_ned[1],
        -s * dp_ned[0] + c * dp_ned[1],
        dp_ned[2],
    ]
}

/// Inverse of [`ned_to_heading`].
pub fn heading_to_ned(dp_h: [f64; 3], yaw_rad: f64) -> [f64; 3] {
    let (s, c) = yaw_rad.sin_cos();
    [
        c * dp_h[0] - s * dp_h[1],
        s * dp_h[0] + c * dp_h[1],
        dp_h[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line_traj(n: usize) -> Trajectory {
        Trajectory {
            name: "t".into(),
            rate_hz: 10.0,
            acc_frd_mps2: (0..n).map(|i| [i as f32, 0.0, -9.81]).collect(),
            gyro_frd_rps: vec![[0.0, 0.0, 0.1]; n],
            pos_ned_m: (0..n).map(|i| [i as f64, 2.0 * i as f64, 0.0]).collect(),
            yaw_imu_rad: vec![0.3; n],
            att0_rpy_rad: [0.0; 3],
        }
    }

    #[test]
    fn stacked_windows_put_each_imus_channels_after_the_previous_imus() {
        let a = line_traj(25);
        // a second IMU of the same flight, told apart by its values, one sample shorter
        let mut b = line_traj(24);
        for (i, (acc, gyro)) in b
            .acc_frd_mps2
            .iter_mut()
            .zip(&mut b.gyro_frd_rps)
            .enumerate()
        {
            *acc = [100.0 + i as f32, 200.0, 300.0];
            *gyro = [400.0, 500.0, 600.0 + i as f32];
        }
        let w = make_stacked_windows(&[&a, &b], 10, 5);
        // both still give starts 0, 5, 10 (10 + 10 < 24)
        assert_eq!((w.imus, w.channels(), w.count()), (2, 12, 3));
        let single = make_windows(&[&a], 10, 5);
        assert_eq!(
            (&w.start, &w.dp_ned_m, &w.yaw0_rad),
            (&single.start, &single.dp_ned_m, &single.yaw0_rad)
        );
        let x = w.input(1);
        assert_eq!(x.len(), 12 * 10);
        // IMU 1 first: its six channels exactly as the single-IMU window
        assert_eq!(&x[..60], single.input(1));
        // then IMU 2, same samples 5..15: acc x, y, z, gyro x, y, z
        assert_eq!((x[60], x[69]), (105.0, 114.0));
        assert_eq!((x[70], x[80], x[90], x[100]), (200.0, 300.0, 400.0, 500.0));
        assert_eq!((x[110], x[119]), (605.0, 614.0));
        // the shorter IMU limits the cut
        let short = line_traj(19);
        assert_eq!(make_stacked_windows(&[&a, &short], 10, 5).count(), 2);
        assert_eq!(make_stacked_windows(&[], 10, 5).count(), 0);
    }

    #[test]
    fn windows_chain_and_label_end_minus_start() {
        let t = line_traj(25);
        let w = make_windows(&[&t], 10, 5);
        // Starts 0, 5, 10 (10 + 10 < 25), 15 needs p(25): not available.
        assert_eq!(w.start, vec![0, 5, 10]);
        assert_eq!(w.dp_ned_m[0], [10.0, 20.0, 0.0]);
        // Channel 0 of window 1 is acc x of samples 5..15.
        assert_eq!(w.input(1)[0], 5.0);
        assert_eq!(w.input(1)[9], 14.0);
        assert_eq!(w.input(1)[5 * 10], 0.1);
    }

    #[test]
    fn context_ends_with_the_window_and_pads_before_the_start() {
        let t = line_traj(25);
        let w = make_windows(&[&t], 10, 5);
        let pad = [-1.0, -2.0, -3.0, -4.0, -5.0, -6.0];
        let c = with_context(&[&t], &w, 2, &pad);
        assert_eq!((c.len, c.count()), (20, 3));
        assert_eq!((&c.start, &c.dp_ned_m), (&w.start, &w.dp_ned_m));
        // window 0 (samples 0..10): 10 padded samples, then the window itself
        assert_eq!(c.input(0)[..10], [-1.0; 10]);
        assert_eq!(c.input(0)[10..20], w.input(0)[..10]);
        assert_eq!(c.input(0)[5 * 20 + 3], -6.0);
        assert_eq!(c.input(0)[5 * 20 + 12], 0.1);
        // window 1 (samples 5..15): 5 padded, then samples 0..15
        assert_eq!(c.input(1)[4], -1.0);
        assert_eq!(c.input(1)[5], 0.0);
        assert_eq!(c.input(1)[19], 14.0);
        // window 2 (samples 10..20): all real, samples 0..20
        assert_eq!(c.input(2)[0], 0.0);
        assert_eq!(c.input(2)[19], 19.0);
        // k = 1 is the windows themselves
        assert_eq!(with_context(&[&t], &w, 1, &pad), w);
    }

    #[test]
    fn heading_rotation_round_trips() {
        let p = [3.0, -4.0, 1.0];
        let y = 2.3;
        let h = ned_to_heading(p, y);
        let back = heading_to_ned(h, y);
        for k in 0..3 {
            assert!((back[k] - p[k]).abs() < 1e-12);
        }
        // Flying along the heading is pure +x in the heading frame.
        let h = ned_to_heading([y.cos(), y.sin(), 0.0], y);
        assert!((h[0] - 1.0).abs() < 1e-12 && h[1].abs() < 1e-12);
    }
}
