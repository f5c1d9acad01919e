//! `mrldm data synth`: synthetic interactions from known parameters.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use mrldm::calibrate::{data, synth};
use mrldm::dynamics::Closing;
use mrldm::profile::Profile;

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The generating driver: MR-LDM parameters (TOML) or a service configuration's first profile.
    ///
    /// A configuration's profile is used whole: its base, MR-IDM and
    /// execution too.
    #[arg(long, required_unless_present = "profile", conflicts_with = "profile")]
    params: Option<PathBuf>,
    /// Built-in driver profiles instead of --params (repeatable): a mixed population.
    ///
    /// Interaction k drives with the (k mod n)-th, as in --profile polite
    /// --profile aggressive --profile passive.
    #[arg(long)]
    profile: Vec<String>,
    /// Number of interactions.
    #[arg(long, default_value_t = 100)]
    interactions: usize,
    /// Seed of the starts and of the decisions.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Standard deviation of the noise on positions (m) and speeds (m/s).
    #[arg(long, default_value_t = 0.0)]
    noise: f64,
    /// Where to write the data (docs/CALIBRATION.md format).
    #[arg(long)]
    out: PathBuf,
    /// Also write the lag's decision in force at every sample, to compare with the labels.
    ///
    /// `interaction_id,t,decision`, empty before the lag's first decision;
    /// `mrldm data label --decisions` reads it.
    #[arg(long)]
    decisions: Option<PathBuf>,
    /// How the lags execute yield ahead and block: `equilibrium` or `target`.
    ///
    /// `equilibrium` is the paper's and every profile's default; `target`
    /// closes the gap visibly (docs/MODEL.md, "Executing the four
    /// decisions"). Overrides the profiles' own setting.
    #[arg(long)]
    closing: Option<String>,
    /// How the starts are drawn: `figure4`, `ramp` or `merger-ahead`.
    ///
    /// `ramp`: the merger slower than the lag and the leader near its
    /// speed; `merger-ahead`: as `ramp`, the merger starting ahead of the lag
    /// (docs/CALIBRATION.md, "Synthetic data").
    #[arg(long, default_value = "figure4")]
    scenes: String,
}

pub fn run(args: SynthArgs) -> Result<()> {
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise {}: must be finite and >= 0", args.noise);
    }
    let mut profiles: Vec<Profile> = match &args.params {
        Some(path) => vec![mrldm::calibrate::params::read_profile(path)?],
        None => args
            .profile
            .iter()
            .map(|name| {
                Profile::builtin(name).with_context(|| {
                    format!("--profile {name}: not a built-in profile ({})", mrldm::profile::BUILTIN.join(", "))
                })
            })
            .collect::<Result<_>>()?,
    };
    if let Some(name) = &args.closing {
        let closing = match name.as_str() {
            "equilibrium" => Closing::Equilibrium,
            "target" => Closing::Target,
            other => bail!("--closing {other}: must be equilibrium or target"),
        };
        profiles.iter_mut().for_each(|p| p.execution.closing = closing);
    }
    let scenes = match args.scenes.as_str() {
        "figure4" => synth::Scenes::Figure4,
        "ramp" => synth::Scenes::Ramp,
        "merger-ahead" => synth::Scenes::MergerAhead,
        other => bail!("--scenes {other}: must be figure4, ramp or merger-ahead"),
    };
    let generated = synth::population_in(scenes, &profiles, args.interactions, args.seed, args.noise)?;
    super::output_dir(&args.out)?;
    if let Some(path) = &args.decisions {
        super::output_dir(path)?;
        let mut w = csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
        w.write_record(["interaction_id", "t", "decision"])?;
        for (it, decisions) in &generated {
            for (s, d) in it.samples.iter().zip(decisions) {
                w.write_record([it.id.as_str(), &s.t.to_string(), d.map_or("", |d| d.name())])?;
            }
        }
        w.flush()?;
    }
    let data: Vec<_> = generated.into_iter().map(|(it, _)| it).collect();
    data::write(&args.out, &data)?;
    let rows: usize = data.iter().map(|i| i.samples.len()).sum();
    super::emit(&format!("{} interactions, {rows} rows -> {}\n", data.len(), args.out.display()))
}
