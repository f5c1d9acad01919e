//! The stepper behind the hosts' [`Transport`] trait: the answers of `mrldm
//! serve`, computed in the host's own process, with no shared memory and
//! nothing to wait for. A host written against `Transport` runs unchanged
//! over shared memory ([`mrldm_shm::HostClient`]), the network
//! (`mrldm-zenoh`) or this; the FMU's embedded mode and the mock host's
//! closed loop use it.

use std::time::{Duration, Instant};

use mrldm_model::profile::{ProfileError, ProfileSpec};
use mrldm_wire::{
    AgentCommand, AgentState, Answer, ResponseHeader, SnapshotHeader, StepError, Transport, PROTOCOL_VERSION,
};

use crate::Stepper;

/// A [`Stepper`] as a [`Transport`].
#[derive(Debug)]
pub struct InProcess {
    stepper: Stepper,
    session: u64,
}

/// The answer to one step: the response header and the stepper's commands,
/// borrowed until the next step.
#[derive(Debug, Clone, Copy)]
pub struct InProcessAnswer<'a> {
    header: ResponseHeader,
    agents: &'a [AgentCommand],
}

impl Answer for InProcessAnswer<'_> {
    fn header(&self) -> &ResponseHeader {
        &self.header
    }
    fn agents(&self) -> &[AgentCommand] {
        self.agents
    }
}

impl InProcess {
    /// A stepper for `capacity` agents with `profiles` and `seed`, under
    /// session `session` (what every snapshot is stamped with).
    pub fn new(capacity: usize, profiles: &[ProfileSpec], seed: u64, session: u64) -> Result<Self, ProfileError> {
        Ok(Self { stepper: Stepper::new(capacity, profiles, seed)?, session })
    }
}

impl Transport for InProcess {
    type Answer<'a> = InProcessAnswer<'a>;

    fn session(&self) -> u64 {
        self.session
    }

    /// Always ready.
    fn wait_for_service(&mut self, _timeout: Duration) -> Result<(), StepError> {
        Ok(())
    }

    fn check_service(&mut self) -> bool {
        true
    }

    /// Steps the stepper on `header` and `agents`. Like
    /// [`mrldm_shm::HostClient::step`] it fills in `protocol_version` and
    /// `session`; the deadline is not needed, the answer is there when this
    /// returns. `compute_ns` is the step's own time.
    fn step(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
        _deadline: Instant,
    ) -> Result<InProcessAnswer<'_>, StepError> {
        let started = Instant::now();
        let header = SnapshotHeader { protocol_version: PROTOCOL_VERSION, session: self.session, ..*header };
        let (mut response, commands, _) = self.stepper.step(&header, agents);
        response.compute_ns = started.elapsed().as_nanos().try_into().unwrap_or(u64::MAX);
        Ok(InProcessAnswer { header: response, agents: commands })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ServiceConfig;
    use mrldm_wire::{AgentFlags, Lane, MAX_LANES};

    #[test]
    fn it_answers_as_the_stepper_does_stamped_with_its_session() {
        let config = ServiceConfig::default();
        let mut lanes = [Lane::default(); MAX_LANES];
        lanes[0] = Lane::main(0, 0.0, 3.5);
        lanes[1] = Lane::ramp(1, 0, -3.5, 3.5, 0.0, 250.0);
        let agents = [
            AgentState::new(1, 0, 95.0, 25.0).with_flags(AgentFlags::CONTROLLED),
            AgentState::new(9, 1, 110.0, 22.0).with_flags(AgentFlags::MERGING).with_d(-3.5),
        ];
        let mut transport = InProcess::new(8, &config.profiles, 3, 42).unwrap();
        let mut stepper = Stepper::new(8, &config.profiles, 3).unwrap();
        let mut lagged = 0;
        for k in 0..50u64 {
            let header = SnapshotHeader {
                protocol_version: 0,
                lane_count: 2,
                session: 0,
                sequence: k + 1,
                time_s: k as f64 * 0.1,
                dt_s: 0.1,
                lanes,
            };
            let answer = transport.step(&header, &agents, Instant::now()).unwrap();
            let stamped = SnapshotHeader { protocol_version: PROTOCOL_VERSION, session: 42, ..header };
            let (want, commands, _) = stepper.step(&stamped, &agents);
            assert_eq!(answer.header().session, 42);
            assert_eq!(ResponseHeader { compute_ns: 0, ..*answer.header() }, want);
            assert_eq!(answer.agents(), commands, "step {k}");
            lagged += commands.iter().filter(|c| c.merger_id == 9).count();
        }
        assert!(lagged > 40, "the lag decided against the merger on {lagged} of 50 steps");
        assert!(transport.check_service() && transport.wait_for_service(Duration::ZERO).is_ok());
    }
}
