//! The paper's Figure 4 (four parameter sets, one scene) and Figure 5 (mode
//! behaviour against beta) as CSV files and PNG plots.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::merge::{Agent, MergeScene, Run, SceneError};
use mrldm_model::model::LagAction;
use mrldm_model::profile::Profile;

/// The four Figure 4 parameter sets: built-in profiles, one per behaviour.
pub const FIGURE4_PROFILES: [&str; 4] = ["polite", "cooperative", "aggressive", "passive"];

/// The beta values of the Figure 5 sweep.
pub const BETA_SWEEP: [f64; 9] = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0];

/// Runs per beta in the sweep, as in the paper.
pub const RUNS_PER_BETA: u64 = 50;

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The scene refused to run.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Writing the CSV failed.
    #[error("writing {}: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The CSV writer's error.
        #[source]
        source: csv::Error,
    },
    /// Drawing the plot failed.
    #[error("drawing {}: {source}", path.display())]
    Plot {
        /// The image.
        path: PathBuf,
        /// The plotting backend's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// The profile of a Figure 4 run: the built-in decision parameters with the
/// MR-IDM parameters held constant (the default, with `v0` at the lag's
/// initial speed so that doing nothing keeps it).
pub fn figure4_profile(name: &str, scene: &MergeScene) -> Option<Profile> {
    let mut p = Profile::builtin(name)?;
    p.mr_idm.idm.v0_mps = scene.lag.v.max(1.0);
    Some(p)
}

/// Runs the four Figure 4 parameter sets.
pub fn figure4(scene: &MergeScene, seed: u64) -> Result<Vec<(&'static str, Run)>, SceneError> {
    FIGURE4_PROFILES
        .iter()
        .map(|&name| {
            let profile = figure4_profile(name, scene).expect("Figure 4 profiles are built in");
            Ok((name, scene.run(&profile, seed)?))
        })
        .collect()
}

/// Writes `run,t,agent,s,d,v,a,decision,p_yield_behind,p_yield_ahead,p_block,p_do_nothing`.
pub fn write_runs_csv(path: &Path, runs: &[(&str, Run)]) -> Result<(), ReportError> {
    let err = |source| ReportError::Csv { path: path.into(), source };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    w.write_record([
        "run",
        "t",
        "agent",
        "s",
        "d",
        "v",
        "a",
        "decision",
        "p_yield_behind",
        "p_yield_ahead",
        "p_block",
        "p_do_nothing",
    ])
    .map_err(err)?;
    for (name, run) in runs {
        for s in &run.samples {
            let probs = s.probabilities.map(|p| p.map(|x| x.to_string())).unwrap_or_default();
            let mut row = vec![
                name.to_string(),
                s.t.to_string(),
                s.agent.name().to_string(),
                s.s.to_string(),
                s.d.to_string(),
                s.v.to_string(),
                s.a.to_string(),
                s.decision.map(|d| d.name().to_string()).unwrap_or_default(),
            ];
            row.extend(probs);
            row.resize(12, String::new());
            w.write_record(&row).map_err(err)?;
        }
    }
    w.flush().map_err(|e| err(e.into()))
}

/// One row of the beta sweep: the mode decision of each run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepRow {
    /// The beta of the runs.
    pub beta: f64,
    /// How many runs had each decision as their mode, column order.
    pub mode_counts: [usize; 4],
}

impl SweepRow {
    /// The most frequent mode over the runs (ties: earlier column).
    pub fn mode(&self) -> LagAction {
        mrldm_model::model::most_frequent(LagAction::ALL, |a| self.mode_counts[a.index()])
            .unwrap_or(LagAction::YieldBehind)
    }
}

/// Figure 5: for each beta, [`RUNS_PER_BETA`] runs of `profile` with seeds
/// `seed, seed + 1, ...`, and the mode decision of each.
pub fn beta_sweep(scene: &MergeScene, profile: &Profile, seed: u64) -> Result<Vec<SweepRow>, SceneError> {
    BETA_SWEEP
        .iter()
        .map(|&beta| {
            let mut p = *profile;
            p.mrldm.beta = beta;
            let mut mode_counts = [0; 4];
            for k in 0..RUNS_PER_BETA {
                if let Some(mode) = scene.run(&p, seed.wrapping_add(k))?.mode_decision() {
                    mode_counts[mode.index()] += 1;
                }
            }
            Ok(SweepRow { beta, mode_counts })
        })
        .collect()
}

/// Writes `beta,runs,mode,yield_behind,yield_ahead,block,do_nothing`.
pub fn write_sweep_csv(path: &Path, rows: &[SweepRow]) -> Result<(), ReportError> {
    let err = |source| ReportError::Csv { path: path.into(), source };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    w.write_record(["beta", "runs", "mode", "yield_behind", "yield_ahead", "block", "do_nothing"]).map_err(err)?;
    for r in rows {
        let runs: usize = r.mode_counts.iter().sum();
        let mut row = vec![r.beta.to_string(), runs.to_string(), r.mode().name().to_string()];
        row.extend(r.mode_counts.iter().map(|c| c.to_string()));
        w.write_record(&row).map_err(err)?;
    }
    w.flush().map_err(|e| err(e.into()))
}

const COLORS: [RGBColor; 4] =
    [RGBColor(0, 114, 178), RGBColor(0, 158, 115), RGBColor(213, 94, 0), RGBColor(120, 120, 120)];

fn plot_err<E: std::error::Error + Send + Sync + 'static>(path: &Path) -> impl Fn(E) -> ReportError + '_ {
    move |e| ReportError::Plot { path: path.into(), source: Box::new(e) }
}

/// Three panels over time for each run: the lag's distance to the merger
/// (front to front), the lag's speed, and its decision.
pub fn plot_figure4(path: &Path, runs: &[(&str, Run)]) -> Result<(), ReportError> {
    let e = plot_err(path);
    let root = BitMapBackend::new(path, (1000, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let panels = root.split_evenly((3, 1));
    let t_max = runs.iter().flat_map(|(_, r)| r.samples.last()).map(|s| s.t).fold(1.0, f64::max);

    let series = |run: &Run, f: &dyn Fn(&crate::Sample, &crate::Sample) -> f64| -> Vec<(f64, f64)> {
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

    for (panel, (title, data)) in panels.iter().zip([("merger ahead of lag (m)", &gaps), ("lag speed (m/s)", &speeds)])
    {
        let mut chart = ChartBuilder::on(panel)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_max, range(data))
            .map_err(&e)?;
        chart.configure_mesh().x_desc("t (s)").draw().map_err(&e)?;
        for (i, ((name, _), points)) in runs.iter().zip(data.iter()).enumerate() {
            let color = COLORS[i % 4];
            chart
                .draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(2)))
                .map_err(&e)?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(&e)?;
    }

    let mut chart = ChartBuilder::on(&panels[2])
        .caption("lag decision", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(100)
        .build_cartesian_2d(0.0..t_max, -0.5..3.5)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_labels(4)
        .y_label_formatter(&|y: &f64| {
            let i = y.round();
            let action = if i >= 0.0 { LagAction::from_index(i as usize) } else { None };
            action.map(|a| a.name().to_string()).unwrap_or_default()
        })
        .draw()
        .map_err(&e)?;
    for (i, (_, run)) in runs.iter().enumerate() {
        let color = COLORS[i % 4];
        let offset = (i as f64 - 1.5) * 0.08;
        let points = run.lag().filter_map(|s| s.decision.map(|d| (s.t, d.index() as f64 + offset)));
        chart.draw_series(points.map(|p| Circle::new(p, 2, color.filled()))).map_err(&e)?;
    }
    root.present().map_err(&e)
}

/// Share of runs per mode decision against beta (log axis).
pub fn plot_sweep(path: &Path, rows: &[SweepRow]) -> Result<(), ReportError> {
    let e = plot_err(path);
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (lo, hi) = rows.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), r| (a.min(r.beta), b.max(r.beta)));
    let mut chart = ChartBuilder::on(&root)
        .caption("mode behaviour over runs against beta", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((lo * 0.8..hi * 1.25).log_scale(), 0.0..1.0)
        .map_err(&e)?;
    chart.configure_mesh().x_desc("beta").y_desc("share of runs").draw().map_err(&e)?;
    for a in LagAction::ALL {
        let color = COLORS[a.index()];
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| (r.beta, r.mode_counts[a.index()] as f64 / r.mode_counts.iter().sum::<usize>().max(1) as f64))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(&e)?
            .label(a.name())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled()))).map_err(&e)?;
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(&e)?;
    root.present().map_err(&e)
}
