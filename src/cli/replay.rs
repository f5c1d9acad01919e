//! `mrldm replay`: re-run the service logic on a recording and check that
//! every response comes out bit for bit the same.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use mrldm::service::record;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// A recording of `mrldm serve --record`.
    file: PathBuf,
    /// Also export every command of the session as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
}

const CSV_COLUMNS: [&str; 12] = [
    "step",
    "sequence",
    "t",
    "id",
    "accel_mps2",
    "decision",
    "status",
    "merger_id",
    "p_yield_behind",
    "p_yield_ahead",
    "p_block",
    "p_do_nothing",
];

pub fn run(args: ReplayArgs) -> Result<()> {
    let mut csv = match &args.csv {
        Some(p) => {
            let mut w = csv::Writer::from_path(p).with_context(|| format!("creating {}", p.display()))?;
            w.write_record(CSV_COLUMNS)?;
            Some(w)
        }
        None => None,
    };
    let mut csv_error = None;
    let outcome = record::replay(&args.file, |r| {
        let Some(w) = csv.as_mut() else { return };
        for c in &r.commands {
            let mut row = vec![
                r.step.to_string(),
                r.snapshot.sequence.to_string(),
                r.snapshot.time_s.to_string(),
                c.id.to_string(),
                c.accel_mps2.to_string(),
                c.decision.to_string(),
                c.status.to_string(),
                c.merger_id.to_string(),
            ];
            row.extend(c.probabilities.iter().map(|p| p.to_string()));
            if let Err(e) = w.write_record(&row) {
                csv_error.get_or_insert(e);
            }
        }
    })?;
    if let Some(e) = csv_error {
        return Err(e).context("writing the CSV");
    }
    if let Some(mut w) = csv {
        w.flush()?;
    }
    let h = &outcome.header;
    let origin = format!("recorded by mrldm {}, iceoryx2 {}, seed {}", h.mrldm_version, h.iceoryx2_version, h.seed);
    if let Some(m) = &outcome.mismatch {
        bail!("{m} ({} steps before it replayed identically; {origin})", outcome.identical);
    }
    let ending = match (outcome.end, outcome.torn) {
        (Some(_), _) => String::new(),
        (None, Some(torn)) => format!(
            "; the recording ends in a torn entry {} (byte {}, {} bytes of it): the service stopped mid-write, so \
             steps after these may be missing",
            torn.entry, torn.byte, torn.bytes
        ),
        (None, None) => {
            "; the recording has no end marker: the service did not stop cleanly, so steps after these may be missing"
                .to_string()
        }
    };
    super::emit(&format!("{} steps replayed, all responses identical ({origin}){ending}\n", outcome.identical))
}
