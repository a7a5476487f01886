//! The daemon's one clock: monotonic µs, anchored once to UNIX time so tlog stamps read as dates.
//!
//! A Raspberry Pi has no RTC: its wall clock steps when NTP or a GNSS time source sets it, often
//! in flight. Nothing the daemon decides may follow such a step, so the engine's time, the tick
//! deadlines and the tlog record stamps all come from [`now_us`]: the wall clock read **once**
//! (at the first call in the process) plus the monotonic time elapsed since. It never goes
//! backwards and never jumps; after a wall-clock step it simply keeps the old offset (a tlog
//! then carries the pre-step dates). `SystemTime` appears nowhere else in `src/` (checked by
//! `scripts/check.sh`).

use std::sync::OnceLock;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Monotonic time expressed in UNIX-epoch µs from a single reading of the wall clock.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    anchor_unix_us: u64,
    anchor: Instant,
}

impl MonotonicClock {
    /// Anchored to the wall clock now (0 if the wall clock reads before 1970).
    pub fn start() -> Self {
        Self::anchored_at(wall_unix_us())
    }

    /// Anchored to `anchor_unix_us` now.
    pub fn anchored_at(anchor_unix_us: u64) -> Self {
        Self {
            anchor_unix_us,
            anchor: Instant::now(),
        }
    }

    /// µs since the UNIX epoch, as the wall clock read at the anchor plus monotonic time since.
    pub fn now_us(&self) -> u64 {
        self.at_us(Instant::now())
    }

    /// The clock's reading at `instant` (the anchor if `instant` is earlier).
    pub fn at_us(&self, instant: Instant) -> u64 {
        let since = instant.saturating_duration_since(self.anchor);
        self.anchor_unix_us
            .saturating_add(u64::try_from(since.as_micros()).unwrap_or(u64::MAX))
    }

    /// The monotonic instant at which the clock reads `t_us` (the anchor if `t_us` is earlier).
    pub fn instant_at(&self, t_us: u64) -> Instant {
        self.anchor + Duration::from_micros(t_us.saturating_sub(self.anchor_unix_us))
    }
}

static PROCESS_CLOCK: OnceLock<MonotonicClock> = OnceLock::new();

/// The process's clock (anchored at its first use).
pub fn process_clock() -> &'static MonotonicClock {
    PROCESS_CLOCK.get_or_init(MonotonicClock::start)
}

/// Now on the process's clock, µs (UNIX epoch at the anchor, monotonic after).
pub fn now_us() -> u64 {
    process_clock().now_us()
}

fn wall_unix_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_from_its_anchor_and_never_goes_back() {
        let c = MonotonicClock::anchored_at(1_700_000_000_000_000);
        let a = c.now_us();
        std::thread::sleep(Duration::from_millis(5));
        let b = c.now_us();
        assert!(a >= 1_700_000_000_000_000);
        assert!(b >= a + 5_000, "{a} {b}");
        // a reading before the anchor is the anchor
        assert_eq!(
            c.at_us(c.anchor - Duration::from_secs(1)),
            1_700_000_000_000_000
        );
    }

    #[test]
    fn instants_and_readings_convert_both_ways() {
        let c = MonotonicClock::anchored_at(5_000_000);
        let i = c.instant_at(7_250_000);
        assert_eq!(i - c.anchor, Duration::from_micros(2_250_000));
        assert_eq!(c.at_us(i), 7_250_000);
        assert_eq!(c.instant_at(1), c.anchor);
    }

    #[test]
    fn the_process_clock_is_one_clock() {
        let a = now_us();
        let b = now_us();
        assert!(b >= a);
        assert!(std::ptr::eq(process_clock(), process_clock()));
    }
}
