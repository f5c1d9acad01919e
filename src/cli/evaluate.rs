//! `mrldm calibrate evaluate`: the MAE of an MR-LDM or RGLC parameter set on labelled data.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use mrldm::calibrate::labels::Label;
use mrldm::calibrate::{data, objective};
use mrldm::model::MrLdm;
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
}

/// Reads RGLC parameters (a TOML table of [`RglcParams`] fields).
fn read_rglc(path: &Path) -> Result<Rglc> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let params: RglcParams = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    Rglc::new(params).with_context(|| format!("in {}", path.display()))
}

pub fn run(args: EvaluateArgs) -> Result<()> {
    let data = data::read(&args.input, args.skip_invalid)?;
    let labelled = mrldm::calibrate::samples::labelled(&data.interactions, args.labels.as_deref())?;
    let refs: Vec<(&data::Interaction, &[Label])> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let score = match if args.rglc { ModelKind::Rglc } else { ModelKind::Mrldm } {
        ModelKind::Mrldm => {
            let (params, spacing) = mrldm::calibrate::params::read(&args.params)?;
            let paper = mrldm::calibrate::label_model::LabelModel::paper();
            objective::score_through(&MrLdm::new(params)?, &spacing, &refs, &paper, args.scoring.scoring())
        }
        ModelKind::Rglc => objective::score_rglc(&read_rglc(&args.params)?, &refs)?,
    };
    super::emit(&(serde_json::to_string_pretty(&score)? + "\n"))
}
