//! `mrldm label`: ground-truth behaviour labels from interaction data.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use mrldm::calibrate::labels::Label;
use mrldm::calibrate::{data, labels};
use mrldm::model::LagAction;

#[derive(Debug, Args)]
pub struct LabelArgs {
    /// Interaction data (docs/DATA.md).
    input: PathBuf,
    /// Where to write `interaction_id,t,label`.
    #[arg(long)]
    out: PathBuf,
    /// Drop malformed rows (counted) instead of failing on the first.
    #[arg(long)]
    skip_invalid: bool,
    /// The decisions that generated the data (`mrldm synth --decisions`):
    /// print how the labels agree with them.
    #[arg(long)]
    decisions: Option<PathBuf>,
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
    let mut agreement = Agreement::default();
    for it in &data.interactions {
        let Some(ls) = labels::label(it) else {
            dropped += 1;
            continue;
        };
        labelled += 1;
        for (s, l) in it.samples.iter().zip(ls) {
            *counts.entry(l.name()).or_default() += 1;
            w.write_record([it.id.as_str(), &s.t.to_string(), l.name()])?;
            if let Some((path, map)) = &decisions {
                let d = map.get(&(it.id.clone(), s.t.to_bits())).with_context(|| {
                    format!("{}: no decision for interaction {} at t = {}", path.display(), it.id, s.t)
                })?;
                agreement.add(*d, l);
            }
        }
    }
    w.flush()?;
    let mut text = format!(
        "{labelled} interactions labelled, {dropped} dropped (shorter than {} s or without a leader), {} rows skipped\n",
        labels::MIN_DURATION_S,
        data.skipped_rows
    );
    for (name, n) in counts {
        text += &format!("  {name}: {n} samples\n");
    }
    if decisions.is_some() {
        text += &agreement.table();
    }
    text += &format!("wrote {}\n", args.out.display());
    super::emit(&text)
}

/// The labels against the decisions that generated the data.
#[derive(Default)]
struct Agreement {
    /// (decision, label) -> samples.
    cells: BTreeMap<(&'static str, &'static str), usize>,
    /// Samples with a decision, and those whose label is the one it should leave.
    decided: usize,
    agree: usize,
}

impl Agreement {
    fn add(&mut self, decision: Option<LagAction>, label: Label) {
        *self.cells.entry((decision.map_or("none", |d| d.name()), label.name())).or_default() += 1;
        if let Some(d) = decision {
            self.decided += 1;
            self.agree += usize::from(Label::of_decision(d) == label);
        }
    }

    /// Samples per cell, and the share of decided samples whose label is
    /// their decision's.
    fn table(&self) -> String {
        let labels = [Label::DoNothing, Label::YieldBehind, Label::GapClosing].map(Label::name);
        let mut rows: Vec<&str> = self.cells.keys().map(|(d, _)| *d).collect();
        rows.dedup();
        let mut t = format!("labels against the generating decisions (samples):\n  {:<12}", "decision");
        for l in labels {
            t += &format!(" {l:>12}");
        }
        t += "\n";
        for d in rows {
            t += &format!("  {d:<12}");
            for l in labels {
                t += &format!(" {:>12}", self.cells.get(&(d, l)).copied().unwrap_or(0));
            }
            t += "\n";
        }
        let share = if self.decided > 0 { 100.0 * self.agree as f64 / self.decided as f64 } else { 0.0 };
        t + &format!(
            "  {share:.1} % of {} decided samples carry their decision's label (yield ahead and block: gap_closing)\n",
            self.decided
        )
    }
}
