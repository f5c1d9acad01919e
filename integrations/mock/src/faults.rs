//! Faults the mock host can inject into the snapshots it sends, and the
//! status the service documents for each.

use mrldm_wire::{AgentStatus, SnapshotStatus};

/// One kind of bad input. Its name (`nan`, `negative_speed`, ...) is the
/// command line's and the summary's.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    strum::IntoStaticStr,
    strum::EnumString,
    strum::Display,
    strum::EnumIter,
)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum), value(rename_all = "snake_case"))]
#[strum(serialize_all = "snake_case")]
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
    /// Its name.
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// What the service reports for it: an agent status of the faulty agent,
    /// or a snapshot status bit.
    pub fn expected(self) -> Expected {
        match self {
            Fault::Nan | Fault::Inf => Expected::Agent(AgentStatus::NonFinite),
            Fault::NegativeSpeed => Expected::Agent(AgentStatus::NegativeSpeed),
            Fault::DuplicateId => Expected::Agent(AgentStatus::DuplicateId),
            Fault::UnknownLane => Expected::Agent(AgentStatus::UnknownLane),
            Fault::OverCapacity => Expected::Snapshot(SnapshotStatus::OVER_CAPACITY),
            Fault::TimeBackwards => Expected::Snapshot(SnapshotStatus::TIME_BACKWARDS),
            Fault::RepeatSeq => Expected::Snapshot(SnapshotStatus::REPEATED_SEQUENCE),
        }
    }
}

/// The documented answer to a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expected {
    /// This status on the faulty agent's command.
    Agent(AgentStatus),
    /// This bit in the response's snapshot status.
    Snapshot(SnapshotStatus),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        use strum::IntoEnumIterator;
        for f in Fault::iter() {
            assert_eq!(f.name().parse::<Fault>(), Ok(f));
        }
        assert_eq!(Fault::NegativeSpeed.name(), "negative_speed");
        assert!("oops".parse::<Fault>().is_err());
    }
}
