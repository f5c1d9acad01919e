//! The decision phase on worker threads: the same responses, bit for bit,
//! for any number of threads.

use mrldm::bench::synthetic::SyntheticScene;
use mrldm::service::{ServiceConfig, Stepper};
use mrldm_wire::{AgentCommand, ResponseHeader};

/// Every response of `steps` steps of the synthetic scene of `agents`
/// agents, decided on `threads` threads, as bytes, and how many commands
/// carried a lag's decision.
fn responses(agents: usize, steps: usize, threads: usize) -> (Vec<u8>, usize) {
    let config = ServiceConfig::default();
    let mut stepper = Stepper::new(agents, &config.profiles, 7).unwrap();
    stepper.set_threads(threads).unwrap();
    assert_eq!(stepper.threads(), threads);
    let mut scene = SyntheticScene::new(agents);
    let (mut out, mut lag_decisions) = (Vec::new(), 0);
    for _ in 0..steps {
        scene.advance();
        let (header, commands, _) = stepper.step(&scene.header, &scene.agents);
        out.extend_from_slice(bytemuck_header(&header));
        for c in commands {
            out.extend_from_slice(command_bytes(c));
            lag_decisions += usize::from(c.decision != 0);
        }
    }
    (out, lag_decisions)
}

fn bytemuck_header(h: &ResponseHeader) -> &[u8] {
    // SAFETY: a repr(C) struct of integers without padding (the wire's
    // layout test checks it), read as its bytes.
    unsafe { std::slice::from_raw_parts((h as *const ResponseHeader).cast::<u8>(), size_of::<ResponseHeader>()) }
}

fn command_bytes(c: &AgentCommand) -> &[u8] {
    // SAFETY: as above; the floats compared bit for bit.
    unsafe { std::slice::from_raw_parts((c as *const AgentCommand).cast::<u8>(), size_of::<AgentCommand>()) }
}

#[test]
fn any_number_of_threads_gives_the_same_responses_bit_for_bit() {
    // 4000 agents: above PARALLEL_MIN_AGENTS, so the pool decides them.
    const { assert!(4000 >= mrldm::engine::stepper::PARALLEL_MIN_AGENTS) };
    let (one, lag_decisions) = responses(4000, 1000, 1);
    assert!(lag_decisions > 100_000, "the lags' games are played: {lag_decisions} decisions");
    for threads in [2, 3, 8] {
        let (other, _) = responses(4000, 1000, threads);
        assert!(other == one, "{threads} threads: the responses differ from one thread's");
    }
}
