//! `mrldm calibrate evaluate`: the MAE of an MR-LDM or RGLC parameter set on labelled data.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use mrldm::calibrate::labels::Label;
use mrldm::calibrate::{data, objective};
use mrldm::lag::MrLdm;
use mrldm::rglc::{Rglc, RglcParams};

use super::{ModelKind, ScoringArg};

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// Interaction data (docs/CALIBRATION.md).
    input: PathBuf,
    /// The parameters: MR-LDM's (a TOML table, or a service configuration's first profile), or with --rglc RGLC's.
    #[arg(long)]
    params: PathBuf,
    /// The parameters are the RGLC baseline's (as `mrldm calibrate global --rglc` writes them).
    #[arg(long)]
    rglc: bool,
    /// Labels from `mrldm data label`; computed from the data when absent.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// MR-LDM: score each sample by its own state's QRE (the paper's) or by the QRE where its decision window began.
    #[arg(long, value_enum, default_value = "each-sample", conflicts_with = "rglc")]
    scoring: ScoringArg,
    /// Drop malformed data rows (counted) instead of failing on the first.
    #[arg(long)]
    skip_invalid: bool,
    /// Score each label from the lag's state this many seconds earlier (docs/CALIBRATION.md, "Horizon").
    #[arg(long, default_value_t = 0.0, value_name = "H", value_parser = super::horizon)]
    horizon: f64,
}

/// The score, and the horizon it was scored at when not 0.
#[derive(serde::Serialize)]
struct Scored {
    #[serde(flatten)]
    score: objective::Score,
    #[serde(skip_serializing_if = "Option::is_none")]
    horizon_s: Option<f64>,
}

/// Reads RGLC parameters (a TOML table of [`RglcParams`] fields).
fn read_rglc(path: &Path) -> Result<Rglc> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let params: RglcParams = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    Rglc::new(params).with_context(|| format!("in {}", path.display()))
}

pub fn run(args: EvaluateArgs) -> Result<()> {
    let data = data::read(&args.input, args.skip_invalid)?;
    let (mut owned, mut borrowed) = (Vec::new(), Vec::new());
    let refs: Vec<(&data::Interaction, &[Label])> =
        super::labelled(&data.interactions, args.labels.as_deref(), args.horizon, &mut owned, &mut borrowed)?;
    let score = match if args.rglc { ModelKind::Rglc } else { ModelKind::Mrldm } {
        ModelKind::Mrldm => {
            let (params, spacing) = mrldm::calibrate::params::read(&args.params)?;
            let paper = mrldm::calibrate::label_model::LabelModel::paper();
            objective::score_through(&MrLdm::new(params)?, &spacing, &refs, &paper, args.scoring.scoring())
        }
        ModelKind::Rglc => objective::score_rglc(&read_rglc(&args.params)?, &refs)?,
    };
    let scored = Scored { score, horizon_s: (args.horizon > 0.0).then_some(args.horizon) };
    super::super::emit(&(serde_json::to_string_pretty(&scored)? + "\n"))
}
