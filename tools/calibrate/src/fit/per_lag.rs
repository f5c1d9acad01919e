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

/// A per-lag calibration's MAEs over all its lags' observations (each lag
/// weighted by its observations), with and without `do_nothing`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerLagTotals {
    /// MAE over every observation of every lag.
    pub mae: f64,
    /// MAE over the observations not labelled `do_nothing`.
    pub mae_without_do_nothing: f64,
    /// Observations, all lags.
    pub observations: usize,
}

impl PerLagTotals {
    /// The totals of `fits` (zeros when there are none).
    pub fn of<C>(fits: &[LagFit<C>]) -> Self {
        let (mut total, mut n, mut total_no_dn, mut n_no_dn) = (0.0, 0usize, 0.0, 0usize);
        for f in fits {
            let score = &f.fit.score;
            let dn = score.per_label.get(Label::DoNothing.name()).map_or(0, |s| s.observations);
            total_no_dn += score.mae_without_do_nothing * (score.observations - dn) as f64;
            n_no_dn += score.observations - dn;
            total += score.mae * score.observations as f64;
            n += score.observations;
        }
        let mean = |t: f64, n: usize| if n > 0 { t / n as f64 } else { 0.0 };
        Self { mae: mean(total, n), mae_without_do_nothing: mean(total_no_dn, n_no_dn), observations: n }
    }
}

/// Writes the per-lag CSV (`interaction_id`, the model's parameters, `mae`,
/// `observations`, `dominant_label`) that [`crate::report::read_per_lag`]
/// reads back.
pub fn write_per_lag<C: Calibrated>(path: &std::path::Path, fits: &[LagFit<C>]) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_path(path)?;
    let mut header = vec!["interaction_id".to_string()];
    header.extend(C::NAMES.iter().map(|n| n.to_string()));
    header.extend(["mae", "observations", "dominant_label"].map(String::from));
    w.write_record(&header)?;
    for f in fits {
        let score = &f.fit.score;
        let mut row = vec![f.interaction_id.clone()];
        row.extend(f.fit.params.values().iter().map(|v| v.to_string()));
        row.extend([score.mae.to_string(), score.observations.to_string(), f.dominant_label.name().to_string()]);
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}

/// A service configuration with one population profile, `population`,
/// whose members are the lags' calibrated parameters: `mrldm serve
/// --config` with it gives each agent of profile 0 one of them, chosen by
/// its id. `load_path` is named in its comment.
pub fn population_toml(fits: &[LagFit<MrLdmSetup>], load_path: &str) -> Result<String, toml::ser::Error> {
    let members: Vec<mrldm_model::lag::MrLdmParams> = fits.iter().map(|f| f.fit.params.params).collect();
    let profile = mrldm_model::profile::Profile::default();
    let entry = mrldm_model::profile::ProfileEntry::of("population", &profile, &members);
    let mut root = toml::Table::new();
    root.insert("profile".into(), toml::Value::Array(vec![toml::Value::try_from(entry)?]));
    Ok(format!(
        "# {} lags calibrated one by one by mrldm calibrate per-lag: each agent of profile 0 drives with one of\n# them, chosen by its id. Load with: mrldm serve --config {load_path}\n{}",
        members.len(),
        toml::to_string(&root)?
    ))
}
