//! The paper's Figure 4 (four parameter sets, one scene) and Figure 5 (mode
//! behaviour against beta) as CSV files; `mrldm-plot` draws them.

use std::path::{Path, PathBuf};

use crate::merge::{MergeScene, Run, SceneError};
use mrldm_model::lag::LagAction;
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
        mrldm_model::lag::most_frequent(LagAction::ALL, |a| self.mode_counts[a.index()])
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
