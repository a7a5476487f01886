//! SVG plots of GT against predicted tracks, like the paper's figures: along-track distance vs
//! height for vertical trajectories (x–z), North vs East for horizontal ones (x–y).
//!
//! Drawn by [`crate::report::svg`] (plotters' SVG backend: text as `<text>`, no font files).

use std::path::Path;

use crate::report::svg::{Plot, Series};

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

/// Writes one SVG with the GT track and each predicted series (the report's plot: one
/// plotting stack for every picture).
pub fn plot_tracks(
    file: &Path,
    title: &str,
    vertical: bool,
    gt: &[[f64; 3]],
    series: &[(String, Vec<[f64; 3]>)],
) -> Result<(), String> {
    let gt_xy = project(vertical, gt, gt);
    let tracks: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|(_, s)| project(vertical, gt, s))
        .collect();
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    if !gt_xy
        .iter()
        .chain(tracks.iter().flatten())
        .any(|p| finite(&p))
    {
        return Err("nothing to plot".into());
    }
    let (x_label, y_label) = if vertical {
        ("along-track distance [m]", "height [m]")
    } else {
        ("East [m]", "North [m]")
    };
    const COLOURS: [&str; 5] = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#17becf"];
    let mut lines = vec![Series::new("GT", "black", gt_xy)];
    for (k, ((label, _), xy)) in series.iter().zip(tracks).enumerate() {
        lines.push(Series::new(label, COLOURS[k % COLOURS.len()], xy));
    }
    let plot = Plot {
        title: title.to_string(),
        x_label: x_label.into(),
        y_label: y_label.into(),
        series: lines,
        equal_aspect: false,
    };
    std::fs::write(file, plot.to_svg()).map_err(|e| format!("{}: {e}", file.display()))
}
