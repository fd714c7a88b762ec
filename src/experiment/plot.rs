//! Figure 2's learning curves: deterministic return against env steps, the mean over seeds with
//! a ± one-std band, one panel per task, as PNG and SVG.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

const PANEL: (u32, u32) = (560, 420);
const COLORS: [RGBColor; 5] = [
    RGBColor(120, 120, 120),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
];

/// (env steps, mean, std) along a curve.
pub type Band = Vec<(f64, f64, f64)>;

/// One task's panel: its title, the expert's return, and a band per algorithm.
pub struct Panel {
    pub title: String,
    pub expert: Option<f64>,
    /// (legend label, colour index, band), drawn in this order.
    pub series: Vec<(&'static str, usize, Band)>,
}

/// Mean and std over seeds at each env step count where any seed has a checkpoint; all seeds
/// of one algorithm share a cadence, so the steps line up.
pub fn mean_band(curves: &[&[(f64, f64)]]) -> Band {
    let mut at: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for curve in curves {
        for &(steps, ret) in *curve {
            at.entry(steps as u64).or_default().push(ret);
        }
    }
    at.into_iter()
        .map(|(steps, v)| {
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            (steps as f64, mean, std)
        })
        .collect()
}

pub fn learning_curves(results: &[Panel], png: &Path, svg: &Path) -> Result<()> {
    static FONT: Once = Once::new();
    // plotters draws text with the fonts registered here, so no system font is needed.
    FONT.call_once(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .unwrap_or_else(|_| panic!("the bundled DejaVu Sans is a valid font"))
    });
    let size = (PANEL.0 * results.len() as u32, PANEL.1);
    draw(BitMapBackend::new(png, size).into_drawing_area(), results)
        .map_err(|e| anyhow!("drawing {}: {e}", png.display()))?;
    draw(SVGBackend::new(svg, size).into_drawing_area(), results).map_err(|e| anyhow!("drawing {}: {e}", svg.display()))
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel]) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    for (area, t) in root.split_evenly((1, panels.len())).iter().zip(panels) {
        let bands: Vec<&(&'static str, usize, Band)> = t.series.iter().filter(|(_, _, b)| !b.is_empty()).collect();
        let expert = t.expert;
        let points = bands.iter().flat_map(|(_, _, b)| b.iter());
        let x_max = points.clone().map(|p| p.0 / 1e6).fold(0.1, f64::max);
        let y_max = points.clone().map(|p| p.1 + p.2).chain(expert).fold(1.0, f64::max) * 1.08;
        let y_min = points.map(|p| p.1 - p.2).fold(0.0, f64::min);
        let mut chart = ChartBuilder::on(area)
            .caption(&t.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..x_max, y_min..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("env steps (millions)")
            .y_desc("return")
            .y_label_formatter(&|y| format!("{y:.0}"))
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        for (label, i, band) in bands {
            let color = COLORS[*i % COLORS.len()];
            let outline: Vec<(f64, f64)> = band
                .iter()
                .map(|p| (p.0 / 1e6, p.1 + p.2))
                .chain(band.iter().rev().map(|p| (p.0 / 1e6, p.1 - p.2)))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(outline, color.mix(0.18).filled()))).map_err(err)?;
            chart
                .draw_series(LineSeries::new(band.iter().map(|p| (p.0 / 1e6, p.1)), color.stroke_width(2)))
                .map_err(err)?
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        }
        if let Some(e) = expert {
            chart
                .draw_series(DashedLineSeries::new([(0.0, e), (x_max, e)], 6, 4, BLACK.into()))
                .map_err(err)?
                .label("expert")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn band_is_the_mean_and_population_std_over_seeds() {
        let a = [(25e3, 100.0), (50e3, 300.0)];
        let b = [(25e3, 300.0), (50e3, 300.0), (75e3, 10.0)];
        let band = mean_band(&[&a, &b]);
        assert_eq!(band, vec![(25e3, 200.0, 100.0), (50e3, 300.0, 0.0), (75e3, 10.0, 0.0)]);
    }
}
