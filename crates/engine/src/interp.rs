//! Linear interpolation, once: `a + (b − a)·w` per axis. The navigator's tracks, the scorer,
//! the simulator's truth, the datasets and the autopilot-clock mapping all interpolate with
//! [`lerp`]; each keeps its own rule for what lies outside or across its samples.

/// `a + (b − a)·w` on every axis (`w` = 0 gives `a`, 1 gives `b`).
pub fn lerp<const N: usize>(a: [f64; N], b: [f64; N], w: f64) -> [f64; N] {
    std::array::from_fn(|k| a[k] + (b[k] - a[k]) * w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_middle() {
        assert_eq!(lerp([1.0, -2.0], [3.0, 2.0], 0.0), [1.0, -2.0]);
        assert_eq!(lerp([1.0, -2.0], [3.0, 2.0], 1.0), [3.0, 2.0]);
        assert_eq!(lerp([1.0], [3.0], 0.25), [1.5]);
    }
}
