//! `mrldm calibrate car-following`: MR-IDM's IDM fitted by replaying each
//! lag behind its recorded leaders, written into the starting profile.

use std::time::Instant;

use anyhow::{Context, Result};

use mrldm::calibrate::data::Interaction;

use super::{write_json, CarFollowingArgs};

/// `car-following`: the lags' IDM, written into the starting profile.
pub(super) fn run(args: &CarFollowingArgs) -> Result<()> {
    use mrldm::calibrate::following;
    let started = Instant::now();
    let data = mrldm::calibrate::data::read(&args.input, args.skip_invalid)?;
    let mut profile = match &args.params {
        Some(p) => mrldm::calibrate::params::read_profile(p)?,
        None => mrldm::profile::Profile::default(),
    };
    let refs: Vec<&Interaction> = data.interactions.iter().collect();
    let search = following::FollowingSearch { starts: args.starts, seed: args.seed, max_iters: args.max_iters };
    let fit = following::calibrate(&refs, profile.mr_idm.idm, search)?;
    profile.mr_idm.idm = fit.params;
    let entry = mrldm::profile::ProfileEntry::of("calibrated", &profile, &[]);
    let mut root = toml::Table::new();
    root.insert("profile".into(), toml::Value::Array(vec![toml::Value::try_from(entry)?]));
    let header = format!(
        "# Car-following calibrated by mrldm calibrate car-following on {} ({} samples, gap RMSE {:.3} m).\n# Load with: mrldm serve --config {}\n",
        args.input.display(),
        fit.score.samples,
        fit.score.rmse_gap_m,
        args.out.display()
    );
    std::fs::write(&args.out, header + &toml::to_string(&root)?)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let report = mrldm::calibrate::report::FollowingSummary {
        data: args.input.display().to_string(),
        params: following::NAMES.iter().map(|n| n.to_string()).zip(following::values(&fit.params)).collect(),
        score: fit.score,
        start: following::NAMES.iter().map(|n| n.to_string()).zip(following::values(&fit.base_params)).collect(),
        start_score: fit.base_score,
        evaluations: fit.evaluations,
        time_s: started.elapsed().as_secs_f64(),
    };
    write_json(&args.out, &report)
}
