//! `mrldm evaluate`: the MAE of an MR-LDM or RGLC parameter set on labelled data.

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
    /// Interaction data (docs/DATA.md).
    input: PathBuf,
    /// The parameters. MR-LDM: a TOML table of its parameters, or a service
    /// configuration whose first `[[profile]]` is used. RGLC: a TOML table of
    /// its parameters (as `mrldm calibrate --model rglc` writes).
    #[arg(long)]
    params: PathBuf,
    /// The model the parameters are for.
    #[arg(long, value_enum, default_value = "mrldm")]
    model: ModelKind,
    /// Labels from `mrldm label`; computed from the data when absent.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// MR-LDM: score each sample by its own state's QRE (the paper's) or by
    /// the QRE where its decision window began.
    #[arg(long, value_enum, default_value = "each-sample")]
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
    let score = match args.model {
        ModelKind::Mrldm => {
            let (params, spacing) = mrldm::calibrate::params::read(&args.params)?;
            let paper = mrldm::calibrate::label_model::LabelModel::paper();
            objective::score_through(&MrLdm::new(params)?, &spacing, &refs, &paper, args.scoring.scoring())
        }
        ModelKind::Rglc if args.scoring != ScoringArg::EachSample => {
            anyhow::bail!("--scoring is for MR-LDM (RGLC's stage games accumulate along the interaction)")
        }
        ModelKind::Rglc => objective::score_rglc(&read_rglc(&args.params)?, &refs)?,
    };
    super::emit(&(serde_json::to_string_pretty(&score)? + "\n"))
}
