//! Fuzzing the service step: arbitrary bytes read as snapshot headers and
//! agent slices, several snapshots per case against one stepper. Whatever
//! arrives, the step must not panic, every number it answers must be finite,
//! and its memory must stay within its capacity.
//!
//! CI runs a bounded number of cases; `MRLDM_FUZZ_CASES=200000 cargo test
//! --release --test fuzz_stepper` runs a longer campaign (docs/SERVICE.md).

use mrldm::service::{ServiceConfig, Stepper};
use mrldm_wire::{AgentFlags, AgentState, SnapshotHeader, PROTOCOL_VERSION};
use proptest::prelude::*;

const CAPACITY: usize = 16;

/// Reads a wire struct from bytes (zero-filled when short).
fn from_bytes<T: Copy + Default>(bytes: &[u8]) -> T {
    let mut value = T::default();
    let n = bytes.len().min(std::mem::size_of::<T>());
    // SAFETY: the wire types are #[repr(C)] plain data (integers and f64,
    // explicit padding fields, no implicit padding), for which every bit
    // pattern is a valid value; at most size_of::<T>() bytes are written.
    unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut value as *mut T).cast::<u8>(), n) };
    value
}

/// Values that break naive numeric code, mixed with ordinary ones.
fn nasty_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
        Just(0.0),
        Just(-0.0),
        Just(1e300),
        -500.0..500.0f64,
        0.0..40.0f64,
    ]
}

/// One snapshot: either raw bytes, or a structured one whose fields are
/// drawn from nasty values (raw bytes almost never reach the model).
/// Longer than 80 lines: one strategy per field of the wire, listed.
#[allow(clippy::too_many_lines)]
fn snapshot() -> impl Strategy<Value = (SnapshotHeader, Vec<AgentState>)> {
    let raw = (prop::collection::vec(any::<u8>(), 0..1600), prop::collection::vec(any::<u8>(), 0..72 * 24)).prop_map(
        |(h, a)| {
            let mut header: SnapshotHeader = from_bytes(&h);
            // Mostly the right version, so the rest is looked at.
            if h.first().is_some_and(|b| b % 4 != 0) {
                header.protocol_version = PROTOCOL_VERSION;
            }
            let agents = a.chunks(72).map(from_bytes::<AgentState>).collect();
            (header, agents)
        },
    );
    let lane = (0..4i32, 0..4u32, -1..4i32, nasty_f64(), nasty_f64(), nasty_f64(), nasty_f64()).prop_map(
        |(id, kind, into, c, w, b, e)| mrldm_wire::Lane {
            id,
            kind,
            merges_into: into,
            reserved: 0,
            center_d_m: c,
            width_m: w,
            start_s_m: b,
            end_s_m: e,
        },
    );
    let agent = (0..24u64, 0..4i32, 0..8u32, 0..3u32, prop::array::uniform6(nasty_f64())).prop_map(
        |(id, lane, flags, profile, [s, d, v, a, l, w])| AgentState {
            id,
            lane,
            flags: flags & (AgentFlags::all().bits() | 4),
            profile,
            reserved: 0,
            s_m: s,
            d_m: d,
            v_mps: v,
            a_mps2: a,
            length_m: l,
            width_m: w,
        },
    );
    let structured = (
        0..10u32,
        prop::collection::vec(lane, 0..9),
        0..6u64,
        nasty_f64(),
        nasty_f64(),
        prop::collection::vec(agent, 0..3 * CAPACITY / 2),
    )
        .prop_map(|(lane_count, lanes, sequence, time_s, dt_s, agents)| {
            let mut header = SnapshotHeader {
                protocol_version: PROTOCOL_VERSION,
                lane_count,
                session: 1,
                sequence,
                time_s,
                dt_s,
                ..Default::default()
            };
            for (slot, l) in header.lanes.iter_mut().zip(lanes) {
                *slot = l;
            }
            (header, agents)
        });
    // A sound road and mostly sound agents near a merge, one field at a
    // time made nasty: these reach the game and the dynamics.
    let near = (0..24u64, 0..3usize, prop::bool::ANY, -60.0..120.0f64, 0.0..35.0f64, 0..40usize, nasty_f64()).prop_map(
        |(id, lane, merging, s, v, poison, nasty)| {
            let (lane, d) = [(0, 0.0), (1, 3.5), (9, -3.5)][lane];
            let mut a = AgentState {
                id,
                lane,
                flags: AgentFlags::CONTROLLED.bits()
                    | if merging || lane == 9 { AgentFlags::MERGING.bits() } else { 0 },
                s_m: s,
                d_m: d,
                v_mps: v,
                length_m: 4.5,
                width_m: 1.8,
                ..Default::default()
            };
            match poison {
                0 => a.s_m = nasty,
                1 => a.d_m = nasty,
                2 => a.v_mps = nasty,
                3 => a.length_m = nasty,
                4 => a.width_m = nasty,
                5 => a.a_mps2 = nasty,
                _ => {}
            }
            a
        },
    );
    let plausible = (prop::collection::vec(near, 0..3 * CAPACITY / 2), 0..30usize, nasty_f64()).prop_map(
        |(agents, poison, nasty)| {
            let mut header = SnapshotHeader {
                protocol_version: PROTOCOL_VERSION,
                lane_count: 3,
                session: 1,
                sequence: u64::MAX, // numbered by the test
                dt_s: 0.1,
                ..Default::default()
            };
            header.lanes[0] = mrldm_wire::Lane::main(0, 0.0, 3.5);
            header.lanes[1] = mrldm_wire::Lane::main(1, 3.5, 3.5);
            header.lanes[2] = mrldm_wire::Lane::ramp(9, 0, -3.5, 3.5, 0.0, 150.0);
            match poison {
                0 => header.dt_s = nasty,
                1 => header.lanes[2].end_s_m = nasty,
                2 => header.lanes[0].width_m = nasty,
                3 => header.time_s = nasty,
                _ => {}
            }
            (header, agents)
        },
    );
    prop_oneof![1 => raw, 2 => structured, 4 => plausible]
}

fn cases() -> u32 {
    std::env::var("MRLDM_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(400)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn any_snapshots_are_answered_safely(steps in prop::collection::vec(snapshot(), 1..12)) {
        let config = ServiceConfig::default();
        let mut stepper = Stepper::new(CAPACITY, &config.profiles, 7).unwrap();
        for (k, (header, agents)) in steps.iter().enumerate() {
            let mut header = *header;
            if header.sequence == u64::MAX {
                header.sequence = k as u64;
                header.time_s = if header.time_s == 0.0 { k as f64 * 0.1 } else { header.time_s };
            }
            let (response, commands, _) = stepper.step(&header, agents);
            let served = &agents[..agents.len().min(CAPACITY)];
            if response.status & mrldm_wire::SnapshotStatus::PROTOCOL_MISMATCH.bits() == 0 {
                let controlled = served.iter().filter(|a| a.agent_flags().contains(AgentFlags::CONTROLLED)).count();
                prop_assert_eq!(commands.len(), controlled);
            }
            prop_assert_eq!(response.agent_count as usize, commands.len());
            for c in commands {
                prop_assert!(c.accel_mps2.is_finite(), "acceleration {} for {:?}", c.accel_mps2, c);
                prop_assert!(c.probabilities.iter().all(|p| p.is_finite() && (0.0..=1.0).contains(p)));
            }
            prop_assert!(stepper.tracked_agents() <= CAPACITY);
            prop_assert!(stepper.allocated_slots() <= CAPACITY);
        }
    }
}
