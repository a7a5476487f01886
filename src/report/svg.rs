//! SVG line plots (axes, ticks, legend, optional equal aspect) drawn with `plotters`' SVG backend,
//! which writes text as `<text>` elements: no font or system dependencies, so plots can be made
//! on the Pi and in CI alike.

use plotters::prelude::*;

/// One line on a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// (x, y) points in data units; a non-finite point lifts the pen.
    pub points: Vec<(f64, f64)>,
    /// Colour: `#rrggbb` or one of the names in [`parse_color`].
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

/// Picture size, px.
pub const SIZE_PX: (u32, u32) = (800, 560);
const MARGIN_PX: u32 = 15;
const X_LABEL_AREA_PX: u32 = 45;
const Y_LABEL_AREA_PX: u32 = 60;

/// `#rrggbb`, or black, white, gray/grey, red, green, blue, orange, purple; anything else is
/// black.
pub fn parse_color(css: &str) -> RGBColor {
    if let Some(hex) = css.strip_prefix('#') {
        if hex.len() == 6 {
            if let Ok(v) = u32::from_str_radix(hex, 16) {
                return RGBColor((v >> 16) as u8, (v >> 8) as u8, v as u8);
            }
        }
    }
    match css {
        "white" => RGBColor(255, 255, 255),
        "gray" | "grey" => RGBColor(128, 128, 128),
        "red" => RGBColor(214, 39, 40),
        "green" => RGBColor(44, 160, 44),
        "blue" => RGBColor(31, 119, 180),
        "orange" => RGBColor(255, 127, 14),
        "purple" => RGBColor(148, 103, 189),
        _ => RGBColor(0, 0, 0),
    }
}

/// The finite pieces of a series (a non-finite point ends a piece).
fn pieces(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !(p.0.is_finite() && p.1.is_finite()))
        .filter(|s| !s.is_empty())
        .map(<[_]>::to_vec)
        .collect()
}

/// Data ranges with 4 % padding; a flat or empty axis gets a unit span.
fn ranges(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let pts = series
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
    let widen = |a: f64, b: f64| {
        let (a, b) = if b - a < 1e-9 {
            (a - 0.5, b + 0.5)
        } else {
            (a, b)
        };
        let pad = (b - a) * 0.04;
        (a - pad, b + pad)
    };
    (widen(x0, x1), widen(y0, y1))
}

/// Grow the ranges so one data unit is as long on both axes of a `w_px` × `h_px` area.
fn equal_aspect(
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (w_px, h_px): (f64, f64),
) -> ((f64, f64), (f64, f64)) {
    let s = ((x1 - x0) / w_px).max((y1 - y0) / h_px);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    (
        (cx - s * w_px / 2.0, cx + s * w_px / 2.0),
        (cy - s * h_px / 2.0, cy + s * h_px / 2.0),
    )
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
    (x, y): ((f64, f64), (f64, f64)),
) -> Result<Chart<'a, 'b>, String> {
    ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(MARGIN_PX)
        .x_label_area_size(X_LABEL_AREA_PX)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(|e| e.to_string())
}

impl Plot {
    /// Render as an SVG document.
    pub fn to_svg(&self) -> String {
        self.render().unwrap_or_else(|e| {
            // plotters fails only on its backend (here: a String); say so in the picture
            format!(
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}"><text x="10" y="20">plot failed: {}</text></svg>"#,
                SIZE_PX.0,
                SIZE_PX.1,
                e.replace('&', "&amp;").replace('<', "&lt;")
            )
        })
    }

    fn render(&self) -> Result<String, String> {
        let (mut xr, mut yr) = ranges(&self.series);
        if self.equal_aspect {
            // the plotting area's size once the caption and label areas are laid out
            let mut scratch = String::new();
            let root = SVGBackend::with_string(&mut scratch, SIZE_PX).into_drawing_area();
            let c = chart(&root, &self.title, (xr, yr))?;
            let (w, h) = c.plotting_area().dim_in_pixel();
            (xr, yr) = equal_aspect(xr, yr, (f64::from(w.max(1)), f64::from(h.max(1))));
        }
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, SIZE_PX).into_drawing_area();
            let e = |e: &dyn std::fmt::Display| e.to_string();
            root.fill(&WHITE).map_err(|x| e(&x))?;
            let mut c = chart(&root, &self.title, (xr, yr))?;
            c.configure_mesh()
                .x_desc(self.x_label.as_str())
                .y_desc(self.y_label.as_str())
                .light_line_style(RGBColor(238, 238, 238))
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 16))
                .draw()
                .map_err(|x| e(&x))?;
            for s in &self.series {
                let style = parse_color(&s.color).stroke_width(2);
                let mut legend = None;
                for piece in pieces(&s.points) {
                    let drawn = if s.dashed {
                        c.draw_series(DashedLineSeries::new(piece, 6, 4, style))
                    } else {
                        c.draw_series(LineSeries::new(piece, style))
                    };
                    legend = Some(drawn.map_err(|x| e(&x))?);
                }
                if let Some(anno) = legend {
                    let dashed = s.dashed;
                    anno.label(s.name.as_str()).legend(move |(x, y)| {
                        let pts = vec![(x, y), (x + 24, y)];
                        if dashed {
                            plotters::element::DashedPathElement::new(pts, 6, 4, style).into_dyn()
                        } else {
                            PathElement::new(pts, style).into_dyn()
                        }
                    });
                }
            }
            if self.series.iter().any(|s| !pieces(&s.points).is_empty()) {
                c.configure_series_labels()
                    .position(SeriesLabelPosition::UpperLeft)
                    .label_font(("sans-serif", 15))
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(120, 120, 120))
                    .draw()
                    .map_err(|x| e(&x))?;
            }
            root.present().map_err(|x| e(&x))?;
        }
        Ok(svg)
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
                    vec![
                        (0.0, 0.0),
                        (1.0, 2.0),
                        (f64::NAN, 1.0),
                        (2.0, 2.5),
                        (3.0, 2.0),
                    ],
                ),
                Series::new("QuadPosNet", "#d62728", vec![(0.0, 0.1), (1.1, 2.2)]).dashed(),
            ],
            equal_aspect: true,
        };
        let svg = p.to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("GT &lt;vs&gt; predicted"), "{svg}");
        assert!(
            svg.contains("\ntruth\n") && svg.contains("\nQuadPosNet\n"),
            "{svg}"
        );
        assert!(svg.contains("#D62728") || svg.contains("#d62728"));
        // the NaN point breaks the solid line into two polylines (+ its legend sample)
        let black = svg
            .split("<polyline")
            .skip(1)
            .map(|rest| rest.split("/>").next().unwrap())
            .filter(|l| l.contains(r##"stroke="#000000" stroke-width="2""##))
            .count();
        assert_eq!(black, 3, "{svg}");
        assert!(!svg.contains("NaN"));
    }

    #[test]
    fn equal_aspect_gives_both_axes_one_scale() {
        let (x, y) = equal_aspect((0.0, 10.0), (0.0, 1.0), (700.0, 350.0));
        assert!(((x.1 - x.0) / 700.0 - (y.1 - y.0) / 350.0).abs() < 1e-12);
        assert!(x.0 <= 0.0 && x.1 >= 10.0 && y.0 <= 0.0 && y.1 >= 1.0);
    }

    #[test]
    fn empty_and_flat_plots_do_not_divide_by_zero() {
        let svg = Plot::default().to_svg();
        assert!(svg.starts_with("<svg") && !svg.contains("NaN") && !svg.contains("inf"));
        let flat = Plot {
            series: vec![Series::new("c", "blue", vec![(1.0, 3.0), (2.0, 3.0)])],
            ..Plot::default()
        };
        let svg = flat.to_svg();
        assert!(!svg.contains("NaN") && svg.contains("<polyline"));
        assert_eq!(parse_color("#1f77b4"), RGBColor(31, 119, 180));
        assert_eq!(parse_color("nonsense"), RGBColor(0, 0, 0));
    }
}
