//! `mrldm clean`: remove what crashed processes left under a prefix.

use anyhow::Result;
use clap::Args;

#[derive(Debug, Args)]
pub struct CleanArgs {
    /// The prefix to clean.
    #[arg(long, default_value = "mrldm")]
    prefix: String,
}

pub fn run(args: CleanArgs) -> Result<()> {
    let dead = mrldm_shm::channels::count_dead_nodes(&args.prefix)?;
    {
        let node = mrldm_shm::channels::node(&args.prefix, "mrldm-clean")?;
        mrldm_shm::channels::cleanup_dead_nodes(&node);
    }
    let released = mrldm_shm::channels::release_prefix(&args.prefix)?;
    let state = if released {
        "no iceoryx2 file of the prefix is left"
    } else {
        "live processes still use the prefix; their files stay"
    };
    super::emit(&format!("prefix {}: removed {dead} dead node(s); {state}\n", args.prefix))
}
