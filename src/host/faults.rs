//! Faults the mock host can inject into the snapshots it sends, and the
//! status the service documents for each.

use std::fmt;
use std::str::FromStr;

use mrldm_ipc::{AgentStatus, SnapshotStatus};

/// One kind of bad input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Fault {
    /// An agent's position is NaN.
    Nan,
    /// An agent's speed is infinite.
    Inf,
    /// An agent's speed is negative.
    NegativeSpeed,
    /// Two agents share an id.
    DuplicateId,
    /// More agents than the service's capacity.
    OverCapacity,
    /// Simulation time goes backwards.
    TimeBackwards,
    /// The previous sequence number again.
    RepeatSeq,
    /// An agent on a lane the road does not have.
    UnknownLane,
}

impl Fault {
    /// Every fault, in the order of the command-line list.
    pub const ALL: [Fault; 8] = [
        Fault::Nan,
        Fault::Inf,
        Fault::NegativeSpeed,
        Fault::DuplicateId,
        Fault::OverCapacity,
        Fault::TimeBackwards,
        Fault::RepeatSeq,
        Fault::UnknownLane,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Fault::Nan => "nan",
            Fault::Inf => "inf",
            Fault::NegativeSpeed => "negative_speed",
            Fault::DuplicateId => "duplicate_id",
            Fault::OverCapacity => "over_capacity",
            Fault::TimeBackwards => "time_backwards",
            Fault::RepeatSeq => "repeat_seq",
            Fault::UnknownLane => "unknown_lane",
        }
    }

    /// What the service reports for it: an agent status of the faulty agent,
    /// or a snapshot status bit.
    pub fn expected(self) -> Expected {
        match self {
            Fault::Nan | Fault::Inf => Expected::Agent(AgentStatus::NonFinite.code()),
            Fault::NegativeSpeed => Expected::Agent(AgentStatus::NegativeSpeed.code()),
            Fault::DuplicateId => Expected::Agent(AgentStatus::DuplicateId.code()),
            Fault::UnknownLane => Expected::Agent(AgentStatus::UnknownLane.code()),
            Fault::OverCapacity => Expected::Snapshot(SnapshotStatus::OVER_CAPACITY.bits()),
            Fault::TimeBackwards => Expected::Snapshot(SnapshotStatus::TIME_BACKWARDS.bits()),
            Fault::RepeatSeq => Expected::Snapshot(SnapshotStatus::REPEATED_SEQUENCE.bits()),
        }
    }
}

/// The documented answer to a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expected {
    /// This status on the faulty agent's command.
    Agent(u32),
    /// This bit in the response's snapshot status.
    Snapshot(u32),
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Fault {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Fault::ALL.iter().copied().find(|f| f.name() == s).ok_or_else(|| {
            let names: Vec<_> = Fault::ALL.iter().map(|f| f.name()).collect();
            format!("unknown fault {s:?}: use a comma list of {}", names.join(","))
        })
    }
}

/// Parses `nan,inf,...` (an empty string is no fault).
pub fn parse_list(list: &str) -> Result<Vec<Fault>, String> {
    list.split(',').map(str::trim).filter(|s| !s.is_empty()).map(str::parse).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_errors_list_the_choices() {
        let all: Vec<_> = Fault::ALL.iter().map(|f| f.name()).collect();
        assert_eq!(parse_list(&all.join(",")).unwrap(), Fault::ALL);
        assert_eq!(parse_list("").unwrap(), vec![]);
        let err = parse_list("nan,oops").unwrap_err();
        assert!(err.contains("oops") && err.contains("repeat_seq"));
    }
}
