//! A minimal SVG line plot (axes, ticks, legend, optional equal aspect), with no font or
//! system dependencies, so plots can be made on the Pi and in CI alike.

use std::fmt::Write;

/// One line on a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// (x, y) points in data units.
    pub points: Vec<(f64, f64)>,
    /// CSS colour.
    pub color: String,
    /// Dashed line.
    pub dashed: bool,
}

impl Series {
    /// A solid series.
    pub fn new(name: &str, color: &str, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            color: color.into(),
            dashed: false,
        }
    }
    /// The same, dashed.
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// A plot.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plot {
    /// Title.
    pub title: String,
    /// X axis label (with unit).
    pub x_label: String,
    /// Y axis label (with unit).
    pub y_label: String,
    /// Lines.
    pub series: Vec<Series>,
    /// Same scale on both axes (maps, trajectories).
    pub equal_aspect: bool,
}

const W: f64 = 800.0;
const H: f64 = 560.0;
const L: f64 = 80.0;
const R: f64 = 20.0;
const T: f64 = 50.0;
const B: f64 = 60.0;

fn nice_step(span: f64) -> f64 {
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let n = if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    };
    n * mag
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Plot {
    /// Render as an SVG document.
    pub fn to_svg(&self) -> String {
        let pts = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| p.0.is_finite() && p.1.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 > x1 {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 - x0 < 1e-9 {
            x0 -= 0.5;
            x1 += 0.5;
        }
        if y1 - y0 < 1e-9 {
            y0 -= 0.5;
            y1 += 0.5;
        }
        let pad_x = (x1 - x0) * 0.04;
        let pad_y = (y1 - y0) * 0.04;
        let (mut x0, mut x1, mut y0, mut y1) = (x0 - pad_x, x1 + pad_x, y0 - pad_y, y1 + pad_y);
        let (pw, ph) = (W - L - R, H - T - B);
        if self.equal_aspect {
            let sx = (x1 - x0) / pw;
            let sy = (y1 - y0) / ph;
            let s = sx.max(sy);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            x0 = cx - s * pw / 2.0;
            x1 = cx + s * pw / 2.0;
            y0 = cy - s * ph / 2.0;
            y1 = cy + s * ph / 2.0;
        }
        let px = |x: f64| L + (x - x0) / (x1 - x0) * pw;
        let py = |y: f64| T + ph - (y - y0) / (y1 - y0) * ph;
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="13">"#
        );
        let _ = write!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = write!(
            s,
            r#"<text x="{}" y="28" text-anchor="middle" font-size="16">{}</text>"#,
            W / 2.0,
            esc(&self.title)
        );
        // grid and ticks
        let (sx, sy) = (nice_step(x1 - x0), nice_step(y1 - y0));
        let mut v = (x0 / sx).ceil() * sx;
        while v <= x1 {
            let x = px(v);
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{T}" x2="{x:.1}" y2="{}" stroke="#ddd"/><text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"##,
                T + ph,
                T + ph + 18.0,
                fmt_tick(v, sx)
            );
            v += sx;
        }
        let mut v = (y0 / sy).ceil() * sy;
        while v <= y1 {
            let y = py(v);
            let _ = write!(
                s,
                r##"<line x1="{L}" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
                L + pw,
                L - 6.0,
                y + 4.0,
                fmt_tick(v, sy)
            );
            v += sy;
        }
        let _ = write!(
            s,
            r##"<rect x="{L}" y="{T}" width="{pw}" height="{ph}" fill="none" stroke="#333"/>"##
        );
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            L + pw / 2.0,
            H - 15.0,
            esc(&self.x_label)
        );
        let _ = write!(
            s,
            r#"<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">{}</text>"#,
            T + ph / 2.0,
            T + ph / 2.0,
            esc(&self.y_label)
        );
        for (i, ser) in self.series.iter().enumerate() {
            let mut d = String::new();
            let mut pen_up = true;
            for &(x, y) in &ser.points {
                if !(x.is_finite() && y.is_finite()) {
                    pen_up = true;
                    continue;
                }
                let _ = write!(
                    d,
                    "{}{:.1},{:.1} ",
                    if pen_up { "M" } else { "L" },
                    px(x),
                    py(y)
                );
                pen_up = false;
            }
            let dash = if ser.dashed {
                r#" stroke-dasharray="6,4""#
            } else {
                ""
            };
            let _ = write!(
                s,
                r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.8"{dash}/>"#,
                ser.color
            );
            let ly = T + 16.0 + i as f64 * 18.0;
            let _ = write!(
                s,
                r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}" stroke-width="3"{dash}/><text x="{}" y="{}">{}</text>"#,
                L + 12.0,
                L + 36.0,
                ser.color,
                L + 42.0,
                ly + 4.0,
                esc(&ser.name)
            );
        }
        s.push_str("</svg>\n");
        s
    }
}

fn fmt_tick(v: f64, step: f64) -> String {
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    if step >= 1.0 {
        format!("{v:.0}")
    } else {
        let decimals = (-step.log10()).ceil() as usize;
        format!("{v:.decimals$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_series_legend_and_escapes_text() {
        let p = Plot {
            title: "GT <vs> predicted".into(),
            x_label: "east [m]".into(),
            y_label: "north [m]".into(),
            series: vec![
                Series::new(
                    "truth",
                    "black",
                    vec![(0.0, 0.0), (1.0, 2.0), (f64::NAN, 1.0), (2.0, 2.5)],
                ),
                Series::new("QuadPosNet", "#d62728", vec![(0.0, 0.1), (1.1, 2.2)]).dashed(),
            ],
            equal_aspect: true,
        };
        let svg = p.to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("GT &lt;vs&gt; predicted"));
        assert_eq!(svg.matches("<path").count(), 2);
        assert!(svg.contains("stroke-dasharray"));
        // the NaN point breaks the line into two pieces
        assert_eq!(svg.split("<path").nth(1).unwrap().matches('M').count(), 2);
    }

    #[test]
    fn empty_and_flat_plots_do_not_divide_by_zero() {
        let svg = Plot::default().to_svg();
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
        let flat = Plot {
            series: vec![Series::new("c", "blue", vec![(1.0, 3.0), (2.0, 3.0)])],
            ..Plot::default()
        };
        assert!(!flat.to_svg().contains("NaN"));
    }
}
