//! How long mergers stand on the ramp in the demo's traffic, seed by seed:
//! the mock host's traffic against the service's logic in process (no
//! transport, so the numbers depend on the seed only).
//!
//! ```sh
//! cargo run --release --example merger_waits -- 20     # seeds 1 to 20
//! ```

use mrldm::mock::in_process;
use mrldm::mock::traffic::TrafficConfig;

fn main() {
    let seeds: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(20);
    println!("seed  mergers  merged  longest stand (s)  collisions  courtesy lane changes");
    let mut within = 0;
    for seed in 1..=seeds {
        let r =
            in_process::run(TrafficConfig { seed, ..TrafficConfig::default() }, seed, 1200).expect("built-in profiles");
        within += usize::from(r.longest_standing_s <= 10.0);
        println!(
            "{seed:>4}  {:>7}  {:>6}  {:>17.1}  {:>10}  {:>21}",
            r.mergers, r.merged, r.longest_standing_s, r.collisions, r.main_lane_changes
        );
    }
    println!("{within} of {seeds} seeds: no merger stood longer than 10 s");
}
