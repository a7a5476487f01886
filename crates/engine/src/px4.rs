//! PX4 EKF2 external vision: when a VISION_POSITION_ESTIMATE may go out at all.
//!
//! EKF2 has no source sets: it fuses EV position whenever `EKF2_EV_CTRL` bit 0 is set, beside
//! GNSS (through an EV–GNSS offset estimator) or alone. While GNSS is good our VPE is the EKF's
//! own `LOCAL_POSITION_NED` echoed back (tracking mode), so fusing it would feed EKF2 its own
//! output as an independent measurement. On PX4 the VPE therefore carries dead reckoning only:
//! - tracking (GNSS good): no VPE; EKF2 runs on GNSS alone;
//! - GNSS lost: the VPE starts, anchored at the last good EKF position; EKF2 takes it within
//!   about a second, first beside GNSS (through its EV–GNSS offset), and resets its horizontal
//!   position to EV when it drops GNSS (about 7 s after the fix went, in PX4 SITL);
//! - GNSS back: the blend slides the VPE onto the GNSS position (offsets up to its bound) and
//!   EKF2 restarts GNSS beside EV without a step; then the VPE stops and EV times out. Above the
//!   bound the VPE stops at once and EKF2 resets to GNSS when it restarts it: while a far-off EV
//!   keeps coming it does not take GNSS back at all (measured, docs/px4.md).
//!
//! ArduPilot is unaffected: there the EKF ignores the VPE while GPS is the active source set.

use crate::nav::NavMode;
use crate::types::AutopilotKind;

/// True when a VPE may be sent to `autopilot` while the navigator is in `mode`.
pub fn vision_wanted(autopilot: Option<AutopilotKind>, mode: NavMode) -> bool {
    !(autopilot == Some(AutopilotKind::Px4) && mode == NavMode::Tracking)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_gets_vision_only_while_dead_reckoning_or_blending() {
        let px4 = Some(AutopilotKind::Px4);
        assert!(!vision_wanted(px4, NavMode::Tracking));
        assert!(vision_wanted(px4, NavMode::DeadReckoning));
        assert!(vision_wanted(px4, NavMode::Blending));
    }

    #[test]
    fn ardupilot_and_others_keep_the_vision_stream_in_every_mode() {
        for ap in [
            Some(AutopilotKind::ArduPilot),
            Some(AutopilotKind::Other(3)),
            None,
        ] {
            for m in [NavMode::Tracking, NavMode::DeadReckoning, NavMode::Blending] {
                assert!(vision_wanted(ap, m), "{ap:?} {m:?}");
            }
        }
    }
}
