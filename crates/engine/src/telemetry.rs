//! What the engine tells the ground station and the shell: the STATUSTEXT queue, NAMED_VALUE_FLOAT telemetry and the status snapshot.

use super::*;

impl Engine {
    pub(super) fn say(&mut self, severity: Severity, text: String) {
        if self.texts.len() >= 8 {
            self.texts.pop_front(); // keep the newest when flooded
        }
        self.texts.push_back((severity, text));
    }

    pub(super) fn push_telemetry(&mut self, t_us: u64, out: &mut Vec<Output>) {
        let st = self.status();
        out.push(Output::NamedValue {
            name: "QPN_DRT".into(),
            value: st.dr_time_s as f32,
        });
        out.push(Output::NamedValue {
            name: "QPN_SIG".into(),
            value: st.sigma_h_m as f32,
        });
        if let Some(r) = st.residual_rms_m {
            out.push(Output::NamedValue {
                name: "QPN_RES".into(),
                value: r as f32,
            });
        }
        let [bn, be] = self.nav.velocity_bias_mps();
        if self.nav.has_model() {
            out.push(Output::NamedValue {
                name: "QPN_BIAS".into(),
                value: bn.hypot(be) as f32,
            });
        }
        if self.nav.mode() == NavMode::Blending {
            out.push(Output::NamedValue {
                name: "QPN_OFS".into(),
                value: self.nav.blend_offset_m() as f32,
            });
        }
        let _ = t_us;
    }

    /// A snapshot for logs and summaries.
    pub fn status(&self) -> EngineStatus {
        let stats = self.nav.stats();
        EngineStatus {
            state: self.state,
            gnss: self.gnss.state(),
            nav: self.nav.mode(),
            dr_time_s: self
                .dr_started_us
                .map(|s| self.last_t_us.saturating_sub(s) as f64 * 1e-6)
                .unwrap_or(0.0),
            sigma_h_m: self.nav.sigma_h_m(self.last_t_us),
            residual_rms_m: self.nav.residual_rms_m(),
            windows: stats.windows,
            failed_windows: stats.failed_windows,
        }
    }
}

/// `12.3m`, or `?` when unknown.
pub(super) fn fmt_m(v: Option<f64>) -> String {
    v.map(|m| format!("{m:.1}m")).unwrap_or_else(|| "?".into())
}
