//! The mock host's figures: the space-time diagram of a run, drawn from its
//! trajectory file (every vehicle of each ramp's main lane and the ramp as a
//! trace of position over time, coloured by the lag decision in force, a
//! panel per ramp), and the
//! benchmark's latency percentiles against agent count.

use std::path::Path;

use mrldm_bench::BenchRun;
use mrldm_mock::traffic::{Kind, RampLayout, RoadLayout, APPROACH_M, MAIN_LEFT};
use mrldm_mock::trajectory;
use mrldm_wire::{Decision, LaneKind};
use plotters::prelude::*;

use crate::PlotError;

/// The colour of each lag decision (colour-blind safe).
fn colour(d: Decision) -> RGBColor {
    let [r, g, b] = d.rgb();
    RGBColor(r, g, b)
}

/// The lag decisions, in wire order.
const DECISIONS: [Decision; 4] = [Decision::YieldBehind, Decision::YieldAhead, Decision::Block, Decision::DoNothing];

/// Draws `png` from the mock host's `csv` (columns as written by
/// [`mrldm_mock::run`]) on the road `layout`: one panel per ramp, stacked,
/// each with the main lane the ramp merges into and the ramp's mergers,
/// from the ramp's approach to just past its end.
pub fn space_time(csv: &Path, png: &Path, layout: &RoadLayout) -> Result<(), PlotError> {
    let ramps = layout.ramps();
    // Per panel: (t, s) points of the main lane, the mergers, each decision.
    type Panel = (Vec<(f64, f64)>, Vec<(f64, f64)>, Vec<Vec<(f64, f64)>>);
    let mut panels: Vec<Panel> = ramps.iter().map(|_| (Vec::new(), Vec::new(), vec![Vec::new(); 4])).collect();
    let range = |r: &RampLayout| (r.gore_s - APPROACH_M).max(0.0)..=r.end_s + 80.0;
    let mut t_max: f64 = 1.0;
    for row in trajectory::read(csv)? {
        t_max = t_max.max(row.t);
        for (r, (plain, mergers, decided)) in ramps.iter().zip(panels.iter_mut()) {
            let merger = row.kind == Kind::Merger && row.lane == r.id;
            if !(merger || (row.lane == r.target && row.kind != Kind::Merger)) || !range(r).contains(&row.s) {
                continue;
            }
            let point = (row.t, row.s);
            match row.decision.and_then(|d| DECISIONS.iter().position(|x| *x == d)) {
                _ if merger => mergers.push(point),
                Some(k) => decided[k].push(point),
                None => plain.push(point),
            }
        }
    }

    let height = 800.max(420 * ramps.len() as u32);
    crate::png(png, (1200, height), |root| {
        root.fill(&WHITE)?;
        for (k, (area, r)) in root.split_evenly((ramps.len().max(1), 1)).iter().zip(ramps).enumerate() {
            let (plain, mergers, decided) = &panels[k];
            let side = if r.target == MAIN_LEFT { "left" } else { "right" };
            let what = match r.kind {
                LaneKind::Auxiliary => "weave (auxiliary lane to an exit)",
                _ => "on-ramp",
            };
            let caption = if ramps.len() == 1 {
                "on-ramp merge: position over time (right main lane and ramp)".to_string()
            } else {
                format!(
                    "ramp {} ({what}, {side}, {:.0} to {:.0} m): its main lane and its mergers",
                    r.id, r.gore_s, r.end_s
                )
            };
            let (lo, hi) = (*range(r).start(), *range(r).end());
            let mut chart = ChartBuilder::on(area)
                .caption(caption, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..t_max, lo..hi)?;
            chart.configure_mesh().x_desc("t (s)").y_desc("s (m)").draw()?;
            let gray = colour(Decision::None);
            chart
                .draw_series(plain.iter().map(|p| Circle::new(*p, 1, gray.filled())))?
                .label("main lane, no merger to react to")
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, gray.filled()));
            chart
                .draw_series(mergers.iter().map(|p| Circle::new(*p, 1, BLACK.filled())))?
                .label("merger (on the ramp or changing lanes)")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
            for (d, points) in DECISIONS.iter().zip(decided) {
                let (name, color) = (d.name(), colour(*d));
                chart
                    .draw_series(points.iter().map(|p| Circle::new(*p, 2, color.filled())))?
                    .label(format!("lag: {name}"))
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
            }
            legend(&mut chart)?;
        }
        Ok(())
    })
}

/// Draws the benchmark's round-trip percentiles (service and raw) against
/// agent count, both axes logarithmic.
pub fn bench_percentiles(png: &Path, runs: &[BenchRun]) -> Result<(), PlotError> {
    crate::png(png, (1000, 650), |root| {
        root.fill(&WHITE)?;
        let xs: Vec<f64> = runs.iter().map(|r| r.agents as f64).collect();
        let all = runs.iter().flat_map(|r| [r.service.p50_ns, r.service.p999_ns, r.raw.p50_ns, r.raw.p999_ns]);
        let (lo, hi) = all.fold((u64::MAX, 0), |(a, b), x| (a.min(x), b.max(x)));
        let (x_lo, x_hi) = (xs.iter().copied().fold(f64::INFINITY, f64::min), xs.iter().copied().fold(1.0, f64::max));
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("round trip, host publish to response ({} mode)", runs.first().map_or("", |r| r.mode.as_str())),
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(
                (x_lo * 0.8..x_hi * 1.25).log_scale(),
                (lo as f64 / 1e3 * 0.7..hi as f64 / 1e3 * 1.4).log_scale(),
            )?;
        chart.configure_mesh().x_desc("agents").y_desc("µs").draw()?;
        type Pick = fn(&BenchRun) -> u64;
        let series: [(&str, Pick, RGBColor); 6] = [
            ("service p50", |r| r.service.p50_ns, RGBColor(0, 114, 178)),
            ("service p99", |r| r.service.p99_ns, RGBColor(86, 180, 233)),
            ("service p99.9", |r| r.service.p999_ns, RGBColor(0, 60, 120)),
            ("raw p50", |r| r.raw.p50_ns, RGBColor(213, 94, 0)),
            ("raw p99", |r| r.raw.p99_ns, RGBColor(230, 159, 0)),
            ("raw p99.9", |r| r.raw.p999_ns, RGBColor(150, 60, 0)),
        ];
        for (name, pick, color) in series {
            let pts: Vec<(f64, f64)> = runs.iter().map(|r| (r.agents as f64, pick(r) as f64 / 1e3)).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))?;
        }
        legend(&mut chart)
    })
}

/// Both figures' legend: upper left, on a white veil.
fn legend<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
) -> crate::Drawn {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
