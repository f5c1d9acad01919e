//! The paper's figures: Figure 4 (four parameter sets, one scene) and
//! Figure 5 (mode behaviour against beta).

use std::path::Path;

use mrldm_model::lag::LagAction;
use mrldm_scenario::merge::{Agent, Run};
use mrldm_scenario::report::SweepRow;
use mrldm_scenario::Sample;
use plotters::prelude::*;

use crate::PlotError;

const COLORS: [RGBColor; 4] =
    [RGBColor(0, 114, 178), RGBColor(0, 158, 115), RGBColor(213, 94, 0), RGBColor(120, 120, 120)];

/// Three panels over time for each run: the lag's distance to the merger
/// (front to front), the lag's speed, and its decision.
pub fn figure4(path: &Path, runs: &[(&str, Run)]) -> Result<(), PlotError> {
    crate::png(path, (1000, 900), |root| {
        root.fill(&WHITE)?;
        let panels = root.split_evenly((3, 1));
        let t_max = runs.iter().flat_map(|(_, r)| r.samples.last()).map(|s| s.t).fold(1.0, f64::max);

        let series = |run: &Run, f: &dyn Fn(&Sample, &Sample) -> f64| -> Vec<(f64, f64)> {
            let merger: Vec<_> = run.samples.iter().filter(|s| s.agent == Agent::Merger).collect();
            run.lag().zip(merger).map(|(l, m)| (l.t, f(l, m))).collect()
        };
        let gaps: Vec<Vec<(f64, f64)>> = runs.iter().map(|(_, r)| series(r, &|l, m| m.s - l.s)).collect();
        let speeds: Vec<Vec<(f64, f64)>> = runs.iter().map(|(_, r)| series(r, &|l, _| l.v)).collect();
        let range = |data: &[Vec<(f64, f64)>]| {
            let (lo, hi) =
                data.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
            let pad = 0.05 * (hi - lo).max(1.0);
            (lo - pad)..(hi + pad)
        };

        for (panel, (title, data)) in
            panels.iter().zip([("merger ahead of lag (m)", &gaps), ("lag speed (m/s)", &speeds)])
        {
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..t_max, range(data))?;
            chart.configure_mesh().x_desc("t (s)").draw()?;
            for (i, ((name, _), points)) in runs.iter().zip(data.iter()).enumerate() {
                let color = COLORS[i % 4];
                chart
                    .draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(2)))?
                    .label(*name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
            chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
        }

        let mut chart = ChartBuilder::on(&panels[2])
            .caption("lag decision", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(100)
            .build_cartesian_2d(0.0..t_max, -0.5..3.5)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_labels(4)
            .y_label_formatter(&|y: &f64| {
                let i = y.round();
                let action = if i >= 0.0 { LagAction::from_index(i as usize) } else { None };
                action.map(|a| a.name().to_string()).unwrap_or_default()
            })
            .draw()?;
        for (i, (_, run)) in runs.iter().enumerate() {
            let color = COLORS[i % 4];
            let offset = (i as f64 - 1.5) * 0.08;
            let points = run.lag().filter_map(|s| s.decision.map(|d| (s.t, d.index() as f64 + offset)));
            chart.draw_series(points.map(|p| Circle::new(p, 2, color.filled())))?;
        }
        Ok(())
    })
}

/// Share of runs per mode decision against beta (log axis).
pub fn sweep(path: &Path, rows: &[SweepRow]) -> Result<(), PlotError> {
    crate::png(path, (900, 500), |root| {
        root.fill(&WHITE)?;
        let (lo, hi) = rows.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), r| (a.min(r.beta), b.max(r.beta)));
        let mut chart = ChartBuilder::on(root)
            .caption("mode behaviour over runs against beta", ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((lo * 0.8..hi * 1.25).log_scale(), 0.0..1.0)?;
        chart.configure_mesh().x_desc("beta").y_desc("share of runs").draw()?;
        for a in LagAction::ALL {
            let color = COLORS[a.index()];
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .map(|r| (r.beta, r.mode_counts[a.index()] as f64 / r.mode_counts.iter().sum::<usize>().max(1) as f64))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
                .label(a.name())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))?;
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
        Ok(())
    })
}
