//! `mrldm data extract`: lag-merger interactions from a mock-host trajectory CSV.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use mrldm::calibrate::data;
use mrldm::lag::Kinematics;
use mrldm::mock::traffic::RoadLayout;
use mrldm::mock::trajectory;

#[derive(Debug, Args)]
pub struct ExtractArgs {
    /// A `mrldm mock-host --csv` file.
    input: PathBuf,
    /// Where to write the interactions (docs/CALIBRATION.md format).
    #[arg(long)]
    out: PathBuf,
    /// Where the mock road's ramp ends, m.
    #[arg(long, default_value_t = RoadLayout::default().ramps()[0].end_s)]
    ramp_end_s: f64,
}

pub fn run(args: ExtractArgs) -> Result<()> {
    let rows = trajectory::read(&args.input)?;
    let points = rows.iter().map(|r| data::TrackPoint {
        step: r.step,
        t: r.t,
        id: r.id,
        lane: r.lane,
        vehicle: data::Vehicle { kin: Kinematics { s: r.s, d: r.d, v: r.v }, len: r.length },
        merger_id: r.merger_id,
    });
    let interactions = data::from_tracks(points, args.ramp_end_s);
    super::output_dir(&args.out)?;
    data::write(&args.out, &interactions)?;
    let rows: usize = interactions.iter().map(|i| i.samples.len()).sum();
    super::emit(&format!("{} interactions, {rows} rows -> {}\n", interactions.len(), args.out.display()))
}
