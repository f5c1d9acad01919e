//! `mrldm data label`: ground-truth behaviour labels from interaction data.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use mrldm::calibrate::data;
use mrldm::calibrate::label_model::LabelModel;
use mrldm::calibrate::labels::{self, Label};
use mrldm::lag::LagAction;

#[derive(Debug, Args)]
pub struct LabelArgs {
    /// Interaction data (docs/CALIBRATION.md).
    input: PathBuf,
    /// Where to write `interaction_id,t,label`.
    #[arg(long)]
    out: PathBuf,
    /// Drop malformed rows (counted) instead of failing on the first.
    #[arg(long)]
    skip_invalid: bool,
    /// The decisions that generated the data (`mrldm data synth --decisions`): print how the labels agree.
    #[arg(long)]
    decisions: Option<PathBuf>,
    /// Write each sample's decision as its label instead of the paper's rule.
    ///
    /// Yield ahead and block are written as gap_closing, no decision yet as
    /// do_nothing: the labels a perfect observer would give synthetic data,
    /// to tell what the rule hides from what the calibration cannot find.
    /// Needs `--decisions`; the same interactions are kept as by the rule.
    #[arg(long, requires = "decisions")]
    from_decisions: bool,
    /// Also write what labels each decision left, the label model `mrldm calibrate global --label-model` takes.
    ///
    /// Per decision with at least 200 samples, the share of its samples with
    /// each label. Needs `--decisions`.
    #[arg(long, requires = "decisions")]
    label_model: Option<PathBuf>,
}

/// Reads `interaction_id,t,decision` (empty: no decision yet).
fn read_decisions(path: &Path) -> Result<HashMap<(String, u64), Option<LagAction>>> {
    Ok(mrldm::calibrate::samples::read(path, "decision", |d| match d {
        "" => Some(None),
        name => LagAction::ALL.into_iter().find(|a| a.name() == name).map(Some),
    })?)
}

pub fn run(args: LabelArgs) -> Result<()> {
    let data = data::read(&args.input, args.skip_invalid)?;
    super::output_dir(&args.out)?;
    let mut w = csv::Writer::from_path(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    w.write_record(["interaction_id", "t", "label"])?;
    let (mut labelled, mut dropped) = (0usize, 0usize);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let decisions = args.decisions.as_deref().map(|p| read_decisions(p).map(|m| (p, m))).transpose()?;
    let mut agreement = labels::Agreement::default();
    for it in &data.interactions {
        let Some(ls) = labels::label(it) else {
            dropped += 1;
            continue;
        };
        labelled += 1;
        for (s, rule) in it.samples.iter().zip(ls) {
            let mut l = rule;
            if let Some((path, map)) = &decisions {
                let d = *map.get(&(it.id.clone(), s.t.to_bits())).with_context(|| {
                    format!("{}: no decision for interaction {} at t = {}", path.display(), it.id, s.t)
                })?;
                agreement.add(d, rule);
                if args.from_decisions {
                    l = d.map_or(Label::DoNothing, Label::of_decision);
                }
            }
            *counts.entry(l.name()).or_default() += 1;
            w.write_record([it.id.as_str(), &s.t.to_string(), l.name()])?;
        }
    }
    w.flush()?;
    let mut text = format!(
        "{labelled} interactions labelled, {dropped} dropped (shorter than {} s or without a leader), {} rows skipped\n",
        labels::MIN_DURATION_S,
        data.skipped_rows
    );
    if args.from_decisions {
        text += "labels: the generating decisions (--from-decisions), not the paper's rule\n";
    }
    for (name, n) in counts {
        text += &format!("  {name}: {n} samples\n");
    }
    if decisions.is_some() {
        text += &agreement.table();
    }
    if let Some(path) = &args.label_model {
        let (model, samples) = LabelModel::measured(&agreement);
        std::fs::write(path, model.to_toml(&samples)).with_context(|| format!("writing {}", path.display()))?;
        text += &format!("wrote {} (what labels each decision left)\n", path.display());
    }
    text += &format!("wrote {}\n", args.out.display());
    super::emit(&text)
}
