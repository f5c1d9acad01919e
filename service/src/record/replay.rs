//! Re-running a recording through the stepper and comparing every answer.

use std::path::Path;

use mrldm_wire::{AgentCommand, ResponseHeader};

use super::*;
use crate::{ServiceConfig, Stepper};

/// Where a replay stopped, when it did not replay everything identically.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Mismatch {
    /// A response came out differently: the first differing field.
    Divergence {
        /// The step index.
        step: u64,
        /// Its snapshot's sequence.
        sequence: u64,
        /// The agent, when the field is one of a command.
        agent: Option<u64>,
        /// The field.
        field: &'static str,
    },
    /// Steps are missing from the recording (dropped by a lossy recorder):
    /// the service's state after them is unknown, so the replay stops.
    Gap {
        /// The first missing step.
        from: u64,
        /// How many are missing.
        missing: u64,
    },
    /// A frame of the file is damaged (the error names it): the replay
    /// stops there.
    Damaged {
        /// The entry and where it starts.
        entry: u64,
        /// Where it starts.
        byte: u64,
        /// What is wrong.
        why: Damage,
    },
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Mismatch::Divergence { step, sequence, agent: Some(agent), field } => {
                write!(f, "step {step} (sequence {sequence}), agent {agent}: {field} differs")
            }
            Mismatch::Divergence { step, sequence, agent: None, field } => {
                write!(f, "step {step} (sequence {sequence}): the response header differs in {field}")
            }
            Mismatch::Gap { from, missing } => write!(
                f,
                "steps {from} to {} ({missing} steps) are missing from this lossy recording; \
                 the service's state after them is unknown, so the replay stops there",
                from + missing - 1
            ),
            Mismatch::Damaged { entry, byte, why } => {
                write!(f, "entry {entry} (byte {byte}) of the file is damaged: {why}; the replay stops there")
            }
        }
    }
}

/// The outcome of a replay.
#[derive(Debug, Clone)]
pub struct Replay {
    /// The recording's header.
    pub header: RecordHeader,
    /// Steps replayed identically.
    pub identical: u64,
    /// Where the replay stopped, if it did not replay everything identically.
    pub mismatch: Option<Mismatch>,
    /// The end marker's (steps answered, steps dropped), if present.
    pub end: Option<(u64, u64)>,
    /// The last frame, if cut short (the service stopped mid-write): the
    /// steps before it were replayed.
    pub torn: Option<TornTail>,
}

/// The first field where two responses differ (compute time excluded).
fn header_divergence(a: &ResponseHeader, b: &ResponseHeader) -> Option<&'static str> {
    let fields: [(&str, bool); 8] = [
        ("protocol_version", a.protocol_version == b.protocol_version),
        ("status", a.status == b.status),
        ("session", a.session == b.session),
        ("sequence", a.sequence == b.sequence),
        ("capacity", a.capacity == b.capacity),
        ("agent_count", a.agent_count == b.agent_count),
        ("invalid_agents", a.invalid_agents == b.invalid_agents),
        ("dropped_agents", a.dropped_agents == b.dropped_agents),
    ];
    fields.iter().find(|(_, same)| !same).map(|(n, _)| *n)
}

fn command_divergence(a: &AgentCommand, b: &AgentCommand) -> Option<&'static str> {
    let same_probs = a.probabilities.iter().zip(&b.probabilities).all(|(x, y)| x.to_bits() == y.to_bits());
    let fields: [(&str, bool); 6] = [
        ("id", a.id == b.id),
        ("accel_mps2", a.accel_mps2.to_bits() == b.accel_mps2.to_bits()),
        ("probabilities", same_probs),
        ("decision", a.decision == b.decision),
        ("status", a.status == b.status),
        ("merger_id", a.merger_id == b.merger_id),
    ];
    fields.iter().find(|(_, same)| !same).map(|(n, _)| *n)
}

/// Re-runs the service logic on the recording at `path`, read one step at
/// a time (constant memory), and compares every response bit for bit
/// (compute time excluded); `each` sees every replayed step. A gap, a
/// divergence or a damaged frame stops it ([`Replay::mismatch`]); a torn
/// last frame ends it ([`Replay::torn`]).
pub fn replay(path: &Path, mut each: impl FnMut(&Record)) -> Result<Replay, RecordError> {
    let mut reader = Reader::open(path)?;
    let header = reader.header().clone();
    let config = ServiceConfig::from_toml(&header.config_toml)
        .map_err(|source| RecordError::Config { path: path.to_path_buf(), source })?;
    let mut stepper = Stepper::new(config.capacity, &config.profiles, header.seed)
        .map_err(|source| RecordError::Profile { path: path.to_path_buf(), source })?;
    let mut outcome = Replay { header, identical: 0, mismatch: None, end: None, torn: None };
    let mut expected = 0u64;
    loop {
        let r = match reader.next_step() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(RecordError::Damaged { entry, byte, why, .. }) => {
                outcome.mismatch = Some(Mismatch::Damaged { entry, byte, why });
                return Ok(outcome);
            }
            Err(e) => return Err(e),
        };
        if r.step != expected {
            outcome.mismatch = Some(Mismatch::Gap { from: expected, missing: r.step.saturating_sub(expected) });
            return Ok(outcome);
        }
        expected += 1;
        let (h, cmds, _) = if outcome.header.echo {
            stepper.echo(&r.snapshot, &r.agents)
        } else {
            stepper.step(&r.snapshot, &r.agents)
        };
        let diverged =
            |agent, field| Mismatch::Divergence { step: r.step, sequence: r.snapshot.sequence, agent, field };
        if let Some(field) = header_divergence(&h, &r.response) {
            outcome.mismatch = Some(diverged(None, field));
            return Ok(outcome);
        }
        if cmds.len() != r.commands.len() {
            outcome.mismatch = Some(diverged(None, "agent_count"));
            return Ok(outcome);
        }
        if let Some((b, field)) =
            cmds.iter().zip(&r.commands).find_map(|(a, b)| command_divergence(a, b).map(|f| (b, f)))
        {
            outcome.mismatch = Some(diverged(Some(b.id), field));
            return Ok(outcome);
        }
        outcome.identical += 1;
        each(&r);
    }
    outcome.end = reader.end();
    outcome.torn = reader.torn_tail();
    if let Some((steps, dropped)) = outcome.end {
        if steps > expected && dropped > 0 {
            outcome.mismatch = Some(Mismatch::Gap { from: expected, missing: steps - expected });
        }
    }
    Ok(outcome)
}
