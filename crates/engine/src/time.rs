//! The engine's clock: receive timestamps clamped so engine time never runs backwards.

/// Turns possibly non-monotonic receive stamps into non-decreasing engine time.
#[derive(Debug, Default, Clone)]
pub struct MonotonicClock {
    last_us: Option<u64>,
    backward_steps: u64,
}

impl MonotonicClock {
    /// Take a receive stamp; return engine time (never less than the previous one).
    pub fn advance(&mut self, t_us: u64) -> u64 {
        match self.last_us {
            Some(last) if t_us < last => {
                self.backward_steps += 1;
                last
            }
            _ => {
                self.last_us = Some(t_us);
                t_us
            }
        }
    }
    /// Current engine time, if any input has arrived.
    pub fn now_us(&self) -> Option<u64> {
        self.last_us
    }
    /// How many stamps went backwards and were clamped.
    pub fn backward_steps(&self) -> u64 {
        self.backward_steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn never_goes_back() {
        let mut c = MonotonicClock::default();
        let got: Vec<u64> = [5, 7, 6, 7, 10, 1].iter().map(|&t| c.advance(t)).collect();
        assert_eq!(got, vec![5, 7, 7, 7, 10, 10]);
        assert_eq!(c.backward_steps(), 2);
    }
}
