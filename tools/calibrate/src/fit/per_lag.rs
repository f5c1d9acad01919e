//! Per-lag calibration: each interaction fitted on its own (driver
//! heterogeneity).

use rayon::prelude::*;
use serde::Serialize;

use crate::data::Interaction;
use crate::labels::Label;
use mrldm_model::rglc::RglcParams;

use super::*;

/// One interaction's own calibration (driver heterogeneity).
#[derive(Debug, Clone, Serialize)]
pub struct LagFit<C> {
    /// The interaction.
    pub interaction_id: String,
    /// Its calibrated parameters and MAE.
    pub fit: Fit<C>,
    /// The label most of its observations carry.
    pub dominant_label: Label,
}

/// [`calibrate`] and [`calibrate_per_lag`] for each calibrated model,
/// compiled here once per model: a caller that goes through this trait
/// does not compile the optimisers again for its own crate (in a release
/// build, that was most of the command line's build).
pub trait Fitting: Calibrated {
    /// [`calibrate`] for this model.
    fn fit(
        data: &[(&Interaction, &[Label])],
        base: Self,
        search: Search,
        progress: &ProgressSink,
    ) -> Result<Fit<Self>, argmin::core::Error>;
    /// [`calibrate_per_lag`] for this model.
    fn fit_per_lag(
        data: &[(&Interaction, &[Label])],
        base: Self,
        search: Search,
        progress: &ProgressSink,
    ) -> Result<Vec<LagFit<Self>>, argmin::core::Error>;
}

macro_rules! fitting {
    ($($model:ty),*) => {$(
        impl Fitting for $model {
            fn fit(
                data: &[(&Interaction, &[Label])],
                base: Self,
                search: Search,
                progress: &ProgressSink,
            ) -> Result<Fit<Self>, argmin::core::Error> {
                calibrate(data, base, search, progress)
            }
            fn fit_per_lag(
                data: &[(&Interaction, &[Label])],
                base: Self,
                search: Search,
                progress: &ProgressSink,
            ) -> Result<Vec<LagFit<Self>>, argmin::core::Error> {
                calibrate_per_lag(data, base, search, progress)
            }
        }
    )*};
}

fitting!(MrLdmSetup, RglcParams, MrLdmWithBeta, MrLdmRampYield, MrLdmLeaderRate);

/// Calibrates every interaction on its own observations, in parallel over
/// interactions (interaction `k` with `search`'s seed plus `k`), advancing
/// `progress` by one per interaction. Deterministic for a seed.
pub fn calibrate_per_lag<C: Calibrated>(
    data: &[(&Interaction, &[Label])],
    base: C,
    search: Search,
    progress: &ProgressSink,
) -> Result<Vec<LagFit<C>>, argmin::core::Error> {
    data.par_iter()
        .enumerate()
        .map(|(k, (it, labels))| {
            let one = [(*it, *labels)];
            let seed = search.seed.wrapping_add(k as u64);
            let fit = calibrate(&one, base, Search { seed, ..search }, &silent())?;
            progress.advance(1);
            let count = |l: Label| labels.iter().filter(|x| **x == l).count();
            let dominant_label =
                mrldm_model::lag::most_frequent([Label::DoNothing, Label::YieldBehind, Label::GapClosing], count)
                    .unwrap_or(Label::DoNothing);
            Ok(LagFit { interaction_id: it.id.clone(), fit, dominant_label })
        })
        .collect()
}
