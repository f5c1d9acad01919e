//! Annealing: calibrations at a rising bounded rationality, each starting
//! where the one before ended.

use serde::Serialize;

use crate::data::Interaction;
use crate::labels::Label;

use super::*;

/// One stage of an annealed calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct AnnealStage {
    /// The bounded rationality the stage calibrated at.
    pub beta: f64,
    /// The stage's best MAE, at that beta.
    pub mae: f64,
    /// Its objective evaluations.
    pub evaluations: u64,
}

/// MR-LDM's calibration through a smoother objective: the MAE at a large
/// `beta` (probabilities that change gradually with the parameters) first,
/// then at each smaller `beta` of `betas` in turn, every stage starting from
/// the previous stage's best. The first stage uses all of `search`'s starts,
/// the later ones refine from one. The result is scored at the last `beta`.
pub fn anneal(
    data: &[(&Interaction, &[Label])],
    base: MrLdmSetup,
    search: Search,
    betas: &[f64],
    progress: &ProgressSink,
) -> Result<(Fit<MrLdmSetup>, Vec<AnnealStage>), argmin::core::Error> {
    let mut current = base;
    let mut stages = Vec::with_capacity(betas.len());
    let mut last: Option<Fit<MrLdmSetup>> = None;
    let mut evaluations = 0;
    for (k, &beta) in betas.iter().enumerate() {
        current.params.beta = beta;
        let stage_search = if k == 0 { search } else { Search { starts: 1, ..search } };
        let fit = calibrate(data, current, stage_search, progress)?;
        evaluations += fit.evaluations;
        stages.push(AnnealStage { beta, mae: fit.score.mae, evaluations: fit.evaluations });
        current = fit.params;
        last = Some(fit);
    }
    let mut fit = match last {
        Some(f) => f,
        None => calibrate(data, base, search, progress)?,
    };
    fit.evaluations = evaluations.max(fit.evaluations);
    Ok((fit, stages))
}
