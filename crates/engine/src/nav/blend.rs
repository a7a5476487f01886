//! GNSS back: the offset between dead reckoning and the returning fix, the bounded-speed blend that removes it, and the jump check that calls a GNSS step a loss.

use super::*;

impl Navigator {
    /// Our own horizontal position at `t_us` (north, east), m: the filter (or the EKF) while
    /// tracking, the dead-reckoned estimate otherwise.
    pub(super) fn own_position_ne(&self, t_us: u64) -> Option<[f64; 2]> {
        if self.mode == NavMode::Tracking {
            self.filter
                .position_ne_m(t_us)
                .or_else(|| self.ekf_track.last().map(|(_, p)| [p[0], p[1]]))
        } else {
            self.estimate_at(t_us).map(|p| [p[0], p[1]])
        }
    }

    /// Check one good-quality fix against our own estimate: true when it is more than
    /// `gate_m` (or 3 σ of our estimate, if more) away from where the steady GNSS-to-ours
    /// offset puts it. Consistent fixes update that offset while tracking.
    pub fn gnss_jumped(&mut self, t_us: u64, fix: &GnssFix, gate_m: f64) -> bool {
        if gate_m.is_nan() || gate_m <= 0.0 || !fix.lat_deg.is_finite() || !fix.lon_deg.is_finite()
        {
            return false;
        }
        let Some(own) = self.own_position_ne(t_us) else {
            return false;
        };
        let sigma_m = self.own_sigma_h_m(t_us);
        let tracking = self.mode == NavMode::Tracking;
        // the first fix defines the reference: its offset is the one it has now
        let c = self.gnss_check.get_or_insert(GnssCheck {
            ref_fix: *fix,
            offset_ne_m: [-own[0], -own[1]],
            samples: 0,
        });
        let g = ne_offset_m(&c.ref_fix, fix);
        let o = [g[0] - own[0], g[1] - own[1]];
        let dev_m = (o[0] - c.offset_ne_m[0]).hypot(o[1] - c.offset_ne_m[1]);
        let jumped = c.samples >= GNSS_CHECK_MIN_SAMPLES && dev_m > gate_m.max(3.0 * sigma_m);
        if !jumped && tracking {
            c.offset_ne_m[0] += GNSS_CHECK_ALPHA * (o[0] - c.offset_ne_m[0]);
            c.offset_ne_m[1] += GNSS_CHECK_ALPHA * (o[1] - c.offset_ne_m[1]);
            c.samples = c.samples.saturating_add(1);
        }
        jumped
    }

    /// GNSS is good again: start blending toward `fix` (or jump straight back when
    /// `immediate`). Returns the horizontal offset our estimate has from GNSS, m.
    pub fn start_recovery(&mut self, t_us: u64, fix: &GnssFix, immediate: bool) -> Option<f64> {
        if self.mode == NavMode::Tracking {
            return None;
        }
        let offset = self.gnss_offset(t_us, fix);
        match (offset, immediate) {
            (Some(o), false) if o[0].hypot(o[1]) <= self.cfg.blend_max_m => {
                self.blend_offset_m = o;
                self.blend_start_m = o;
                self.blend_live_m = o;
                self.blend_k = 1.0;
                self.mode = NavMode::Blending;
            }
            _ => self.finish_recovery(),
        }
        offset.map(|o| o[0].hypot(o[1]))
    }

    /// Our estimate minus the GNSS-derived position (north, east), m.
    pub fn gnss_offset(&self, t_us: u64, fix: &GnssFix) -> Option<[f64; 2]> {
        let anchor = self.anchor?;
        let anchor_fix = anchor.fix?;
        let ne = ne_offset_m(&anchor_fix, fix);
        let gnss = [anchor.pos_ned_m[0] + ne[0], anchor.pos_ned_m[1] + ne[1]];
        let ours = self.estimate_at(t_us)?;
        Some([ours[0] - gnss[0], ours[1] - gnss[1]])
    }

    /// GNSS went bad again while blending: keep dead reckoning from the same anchor.
    pub fn resume_dead_reckoning(&mut self) {
        if self.mode == NavMode::Blending {
            self.mode = NavMode::DeadReckoning;
            self.blend_offset_m = [0.0; 2];
            self.blend_start_m = [0.0; 2];
        }
    }

    /// Blend finished (or skipped): back to tracking the EKF, with a reset.
    pub fn finish_recovery(&mut self) {
        // the EKF moves to the GNSS frame on purpose now (and the GNSS-to-ours offset with it)
        self.filter.follow_next_ekf();
        self.calib.unfreeze();
        self.gnss_check = None;
        self.mode = NavMode::Tracking;
        self.anchor = None;
        self.blend_offset_m = [0.0; 2];
        self.blend_start_m = [0.0; 2];
        self.reset_counter = self.reset_counter.wrapping_add(1);
        self.stats.anchors += 1;
        if let Some((t, p)) = self.ekf_track.last() {
            self.est_track.push(t, p);
        }
    }

    /// Advance the blend by `dt_s` against the live offset (our estimate − GNSS, from the
    /// latest good fix; the last one when None). The share of the offset left in the VPE falls
    /// at `blend_mps` of the offset at the start (faster if that would take longer than
    /// `blend_max_s`), so the blend ends in time however our estimate drifts. True when done.
    pub fn advance_blend(&mut self, dt_s: f64, live_offset_m: Option<[f64; 2]>) -> bool {
        if let Some(o) = live_offset_m.filter(|o| o.iter().all(|v| v.is_finite())) {
            self.blend_live_m = o;
        }
        let d0 = self.blend_start_m[0].hypot(self.blend_start_m[1]);
        let rate = if d0 > 1e-9 {
            (self.cfg.blend_mps / d0).max(1.0 / self.cfg.blend_max_s.max(0.1))
        } else {
            f64::INFINITY
        };
        self.blend_k = (self.blend_k - rate * dt_s.max(0.0)).max(0.0);
        self.blend_offset_m = self.blend_live_m.map(|v| v * self.blend_k);
        let left = self.blend_offset_m[0].hypot(self.blend_offset_m[1]);
        if self.blend_k <= 0.0 || left <= self.cfg.blend_done_m {
            self.blend_offset_m = [0.0; 2];
            return true;
        }
        false
    }

    /// Remaining blend offset, m.
    pub fn blend_offset_m(&self) -> f64 {
        self.blend_offset_m[0].hypot(self.blend_offset_m[1])
    }

    /// The offset still in the VPE (north, east), m: its known error while blending, 0
    /// otherwise.
    pub fn blend_left_ne_m(&self) -> [f64; 2] {
        if self.mode == NavMode::Blending {
            self.blend_offset_m
        } else {
            [0.0; 2]
        }
    }

    pub(super) fn blend_removed_m(&self) -> [f64; 2] {
        // of the live offset, the part no longer in the VPE
        [
            self.blend_live_m[0] - self.blend_offset_m[0],
            self.blend_live_m[1] - self.blend_offset_m[1],
        ]
    }
}
