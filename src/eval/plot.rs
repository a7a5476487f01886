//! SVG plots of GT against predicted tracks, like the paper's figures: along-track distance vs
//! height for vertical trajectories (x–z), North vs East for horizontal ones (x–y).
//!
//! plotters' SVG backend writes text as SVG `<text>` elements, so no font files are needed.

use std::path::Path;

use plotters::prelude::*;

/// Projects NED tracks to the plot plane. Vertical: x = distance along the GT start→end
/// horizontal direction, y = height (−Down). Horizontal: x = East, y = North.
pub fn project(vertical: bool, gt: &[[f64; 3]], p: &[[f64; 3]]) -> Vec<(f64, f64)> {
    if vertical {
        let (s, e) = (
            gt.first().copied().unwrap_or([0.0; 3]),
            gt.last().copied().unwrap_or([1.0, 0.0, 0.0]),
        );
        let (dn, de) = (e[0] - s[0], e[1] - s[1]);
        let l = (dn * dn + de * de).sqrt().max(1e-9);
        let (un, ue) = (dn / l, de / l);
        p.iter()
            .map(|q| ((q[0] - s[0]) * un + (q[1] - s[1]) * ue, -q[2]))
            .collect()
    } else {
        p.iter().map(|q| (q[1], q[0])).collect()
    }
}

/// Writes one SVG with the GT track and each predicted series.
pub fn plot_tracks(
    file: &Path,
    title: &str,
    vertical: bool,
    gt: &[[f64; 3]],
    series: &[(String, Vec<[f64; 3]>)],
) -> Result<(), String> {
    let gt_xy = project(vertical, gt, gt);
    let all: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|(_, s)| project(vertical, gt, s))
        .collect();
    let pts = gt_xy.iter().chain(all.iter().flatten());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !(x0.is_finite() && y0.is_finite()) {
        return Err("nothing to plot".into());
    }
    let pad = |a: f64, b: f64| ((b - a) * 0.05).max(0.5);
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    let root = SVGBackend::new(file, (900, 600)).into_drawing_area();
    let e = |e: &dyn std::fmt::Display| e.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (xl, yl) = if vertical {
        ("along-track distance [m]", "height [m]")
    } else {
        ("East [m]", "North [m]")
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc(xl)
        .y_desc(yl)
        .draw()
        .map_err(|x| e(&x))?;
    chart
        .draw_series(LineSeries::new(gt_xy, BLACK.stroke_width(3)))
        .map_err(|x| e(&x))?
        .label("GT")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)));
    let colours = [RED, BLUE, GREEN, MAGENTA, CYAN];
    for (k, ((label, _), xy)) in series.iter().zip(all).enumerate() {
        let c = colours[k % colours.len()];
        chart
            .draw_series(LineSeries::new(xy, c.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
