//! `mrldm calibrate per-lag`: one parameter set per interaction, written as
//! a CSV, a JSON summary and (for MR-LDM) a population profile.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};

use mrldm::calibrate::data::Interaction;
use mrldm::calibrate::fit::{self, Fitting};
use mrldm::calibrate::labels::Label;
use mrldm::calibrate::report::PerLagSummary;

use super::{bar, scored_with, search_for, write_json, CalibrateArgs};

/// Beside a per-lag CSV, `<out>.population.toml`: a service configuration
/// with one population profile whose members are the calibrated lags, so
/// `mrldm serve --config` gives each new agent one of their parameter sets.
pub(super) fn write_population(out: &Path, fits: &[fit::LagFit<fit::MrLdmSetup>]) -> Result<()> {
    let path = out.with_extension("population.toml");
    let text = fit::population_toml(fits, &path.display().to_string())?;
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    eprintln!("wrote {} (a population of {} parameter sets)", path.display(), fits.len());
    Ok(())
}

pub(super) fn per_lag<C: Fitting>(
    args: &CalibrateArgs,
    refs: &[(&Interaction, &[Label])],
    base: C,
    started: Instant,
) -> Result<Vec<fit::LagFit<C>>> {
    let search = search_for::<C>(args)?;
    let (progress, sink) = bar(refs.len() as u64, "lags")?;
    let fits = C::fit_per_lag(refs, base, search, &sink)?;
    progress.finish_and_clear();
    fit::write_per_lag(&args.out, &fits).with_context(|| format!("writing {}", args.out.display()))?;
    let totals = fit::PerLagTotals::of(&fits);
    let report = PerLagSummary {
        model: args.model.name().into(),
        data: args.input.display().to_string(),
        mae: totals.mae,
        mae_without_do_nothing: totals.mae_without_do_nothing,
        observations: totals.observations,
        interactions: fits.len(),
        parameters: C::NAMES.len(),
        time_s: started.elapsed().as_secs_f64(),
        in_sample: true,
        baselines: Some({
            let counts = mrldm::calibrate::objective::label_counts(refs);
            mrldm::calibrate::objective::Baselines::of(&counts, &counts)
        }),
        scored_with: scored_with(args),
    };
    write_json(&args.out, &report)?;
    Ok(fits)
}
