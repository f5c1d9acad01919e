//! The smallest Rust host: a lag on the main lane, a merger on the ramp
//! beside it, both at constant speed, stepped against `mrldm serve` for
//! 10 s; prints the lag's decision and acceleration once a second.
//!
//! ```sh
//! cargo run --release -- serve &          # first terminal (or `&`)
//! cargo run --release --example host      # this host, on prefix `mrldm`
//! ```
//!
//! A real host integrates its own vehicle dynamics with the answered
//! accelerations; the README's Rust snippet is this file's step.

use std::time::{Duration, Instant};

use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{AgentFlags, AgentState, Decision, Lane, SnapshotHeader, StepError, MAX_LANES};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let prefix = std::env::args().nth(1).unwrap_or_else(|| "mrldm".into());
    let mut client = HostClient::connect(&prefix, ClientOptions::default())?;
    client.wait_for_service(Duration::from_secs(5))?;

    // The road: main lane 0 at d = 0, a ramp 1 beside it that ends at 250 m.
    let mut lanes = [Lane::default(); MAX_LANES];
    lanes[0] = Lane::main(0, 0.0, 3.5);
    lanes[1] = Lane::ramp(1, 0, -3.5, 3.5, 0.0, 250.0);
    let mut header = SnapshotHeader { lane_count: 2, lanes, dt_s: 0.1, ..SnapshotHeader::default() };
    let mut agents = [
        AgentState::new(1, 0, 0.0, 25.0).with_flags(AgentFlags::CONTROLLED),
        AgentState::new(2, 1, 30.0, 22.0).with_flags(AgentFlags::MERGING).with_d(-3.5),
    ];

    for step in 0..100u64 {
        header.sequence = step;
        header.time_s = step as f64 * header.dt_s;
        // Never wait past the step's deadline: a late answer is a fallback.
        match client.step(&header, &agents, Instant::now() + Duration::from_millis(1)) {
            Ok(response) => {
                let lag = response.agents()[0];
                if step % 10 == 0 {
                    let decision = lag.decision_kind().map_or("unknown", Decision::name);
                    println!("t = {:4.1} s  lag: {decision:<12} a = {:+.2} m/s^2", header.time_s, lag.accel_mps2);
                }
                agents[0].a_mps2 = lag.accel_mps2;
            }
            Err(StepError::Timeout) => agents[0].a_mps2 = 0.0, // your fallback (IDM, hold speed)
            Err(e) => return Err(e.into()),
        }
        // The host's own dynamics: here, plain kinematics.
        for a in &mut agents {
            a.v_mps = (a.v_mps + a.a_mps2 * header.dt_s).max(0.0);
            a.s_m += a.v_mps * header.dt_s;
        }
    }
    Ok(())
}
