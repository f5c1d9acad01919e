//! The space-time diagram of a mock-host run, drawn from its trajectory CSV:
//! every vehicle of the merge lane and the ramp as a trace of position over
//! time, coloured by the lag decision in force.

use std::path::Path;

use mrldm_ipc::Decision;
use plotters::prelude::*;

/// Why the diagram could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Reading the CSV failed.
    #[error("reading {path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// Drawing failed.
    #[error("drawing {path}: {message}")]
    Draw {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

/// The colour of each lag decision (colour-blind safe).
fn colour(d: Decision) -> RGBColor {
    match d {
        Decision::YieldBehind => RGBColor(0, 114, 178),
        Decision::YieldAhead => RGBColor(0, 158, 115),
        Decision::Block => RGBColor(213, 94, 0),
        Decision::DoNothing => RGBColor(230, 159, 0),
        Decision::None => RGBColor(190, 190, 190),
    }
}

/// The lag decisions, in wire order.
const DECISIONS: [Decision; 4] = [Decision::YieldBehind, Decision::YieldAhead, Decision::Block, Decision::DoNothing];

/// Draws `png` from the mock host's `csv` (columns as written by
/// [`crate::host::run`]): right main lane and ramp, `s` up to `s_max`.
pub fn space_time(csv: &Path, png: &Path, s_max: f64) -> Result<(), PlotError> {
    let read_err = |m: String| PlotError::Read { path: csv.display().to_string(), message: m };
    let draw_err = |m: String| PlotError::Draw { path: png.display().to_string(), message: m };
    let mut reader = csv::Reader::from_path(csv).map_err(|e| read_err(e.to_string()))?;
    let headers = reader.headers().map_err(|e| read_err(e.to_string()))?.clone();
    let col = |name: &str| headers.iter().position(|h| h == name).ok_or_else(|| read_err(format!("no column {name}")));
    let (ct, ckind, clane, cs, cdec) = (col("t")?, col("kind")?, col("lane")?, col("s")?, col("decision")?);

    // (t, s, colour) points; decided lags on top.
    let mut plain = Vec::new();
    let mut mergers = Vec::new();
    let mut decided: Vec<Vec<(f64, f64)>> = vec![Vec::new(); DECISIONS.len()];
    let mut t_max: f64 = 1.0;
    for rec in reader.records() {
        let rec = rec.map_err(|e| read_err(e.to_string()))?;
        let lane = &rec[clane];
        if lane != "0" && &rec[ckind] != "merger" {
            continue;
        }
        let (Ok(t), Ok(s)) = (rec[ct].parse::<f64>(), rec[cs].parse::<f64>()) else { continue };
        if !(0.0..=s_max).contains(&s) {
            continue;
        }
        t_max = t_max.max(t);
        if &rec[ckind] == "merger" {
            mergers.push((t, s));
        } else if let Some(k) = DECISIONS.iter().position(|d| d.name() == &rec[cdec]) {
            decided[k].push((t, s));
        } else {
            plain.push((t, s));
        }
    }

    let root = BitMapBackend::new(png, (1200, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("on-ramp merge: position over time (right main lane and ramp)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.0..s_max)
        .map_err(|e| draw_err(e.to_string()))?;
    chart.configure_mesh().x_desc("t (s)").y_desc("s (m)").draw().map_err(|e| draw_err(e.to_string()))?;
    let gray = RGBColor(190, 190, 190);
    chart
        .draw_series(plain.iter().map(|p| Circle::new(*p, 1, gray.filled())))
        .map_err(|e| draw_err(e.to_string()))?
        .label("main lane, no merger to react to")
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, gray.filled()));
    chart
        .draw_series(mergers.iter().map(|p| Circle::new(*p, 1, BLACK.filled())))
        .map_err(|e| draw_err(e.to_string()))?
        .label("merger (on the ramp or changing lanes)")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
    for (d, points) in DECISIONS.iter().zip(&decided) {
        let (name, color) = (d.name(), colour(*d));
        chart
            .draw_series(points.iter().map(|p| Circle::new(*p, 2, color.filled())))
            .map_err(|e| draw_err(e.to_string()))?
            .label(format!("lag: {name}"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| draw_err(e.to_string()))?;
    root.present().map_err(|e| draw_err(e.to_string()))
}
