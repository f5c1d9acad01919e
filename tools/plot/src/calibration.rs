//! The calibration's figures: box plots of the per-lag parameters grouped
//! by each lag's dominant ground-truth behaviour (the paper's Figure 6), and
//! a population's parameter histograms.

use std::path::Path;

use mrldm_calibrate::fit::{self, NAMES};
use mrldm_calibrate::report::LagRow;
use plotters::prelude::*;

use crate::PlotError;

const GROUPS: [&str; 3] = ["do_nothing", "yield_behind", "gap_closing"];

/// Box plots of each parameter by dominant label (3 x 3 panels).
pub fn box_plots(path: &Path, rows: &[LagRow]) -> Result<(), PlotError> {
    crate::png(path, (1200, 1000), |root| {
        root.fill(&WHITE)?;
        let panels = root.split_evenly((3, 3));
        for (k, panel) in panels.iter().enumerate() {
            let groups: Vec<Vec<f32>> = GROUPS
                .iter()
                .map(|g| rows.iter().filter(|r| r.dominant_label == *g).map(|r| r.values[k] as f32).collect())
                .collect();
            let all: Vec<f32> = groups.iter().flatten().copied().collect();
            let (lo, hi) = all.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
            let (lo, hi) = if lo.is_finite() { (lo - 0.1, hi + 0.1) } else { (0.0, 1.0) };
            let mut chart = ChartBuilder::on(panel)
                .caption(NAMES[k], ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(40)
                .build_cartesian_2d(GROUPS[..].into_segmented(), lo..hi)?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_label_formatter(&|v| match v {
                    SegmentValue::CenterOf(s) | SegmentValue::Exact(s) => s.to_string(),
                    SegmentValue::Last => String::new(),
                })
                .draw()?;
            let boxes = GROUPS.iter().zip(&groups).filter(|(_, v)| !v.is_empty()).map(|(g, v)| {
                Boxplot::new_vertical(SegmentValue::CenterOf(g), &Quartiles::new(v)).width(40).style(BLUE)
            });
            chart.draw_series(boxes)?;
        }
        Ok(())
    })
}

/// Histograms of each MR-LDM parameter over a population's members (3 x 3
/// panels, 20 bins over the calibration bounds).
pub fn population_histograms(path: &Path, members: &[mrldm_model::lag::MrLdmParams]) -> Result<(), PlotError> {
    crate::png(path, (1200, 1000), |root| {
        root.fill(&WHITE)?;
        let value = |m: &mrldm_model::lag::MrLdmParams, k: usize| {
            [m.phi1, m.phi2, m.phi3, m.phi4, m.phi5, m.phi6, m.phi7, m.phi8, m.tau][k]
        };
        const BINS: usize = 20;
        for (k, panel) in root.split_evenly((3, 3)).iter().enumerate() {
            let (lo, hi) = (fit::LOWER[k], fit::UPPER[k]);
            let mut counts = [0u32; BINS];
            for m in members {
                let u = ((value(m, k) - lo) / (hi - lo)).clamp(0.0, 1.0);
                counts[((u * BINS as f64) as usize).min(BINS - 1)] += 1;
            }
            let top = counts.iter().copied().max().unwrap_or(0).max(1);
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("{} ({} members)", NAMES[k], members.len()), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(40)
                .build_cartesian_2d(lo..hi, 0u32..top + top / 10 + 1)?;
            chart.configure_mesh().disable_x_mesh().draw()?;
            let width = (hi - lo) / BINS as f64;
            let bars = counts.iter().enumerate().map(|(b, &c)| {
                let x0 = lo + b as f64 * width;
                Rectangle::new([(x0, 0), (x0 + width, c)], BLUE.mix(0.6).filled())
            });
            chart.draw_series(bars)?;
        }
        Ok(())
    })
}
