//! SIGINT and SIGTERM in a process that uses iceoryx2.
//!
//! iceoryx2 takes over SIGINT and SIGTERM the first time it needs its signal
//! handler (creating shared memory does): from then on the signals no longer
//! end the process, they are recorded in a flag that iceoryx2 itself clears
//! again whenever it creates shared memory, so a signal can be lost. Call
//! [`install`] at start-up: it lets iceoryx2 install its handler, then
//! chains a handler of ours in front of it that sets a flag nothing clears.
//! Then poll [`termination_requested`] and stop by itself. `mrldm serve` and
//! `mrldm mock-host` do; so should every host.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use iceoryx2_bb_posix::signal::SignalHandler;

static REQUESTED: OnceLock<Arc<AtomicBool>> = OnceLock::new();

fn flag() -> &'static Arc<AtomicBool> {
    REQUESTED.get_or_init(|| {
        // iceoryx2's handler first, so that it never replaces ours later.
        let _ = SignalHandler::termination_requested();
        let flag = Arc::new(AtomicBool::new(false));
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // signal-hook keeps and calls the previous handler (iceoryx2's).
            let _ = signal_hook::flag::register(signal, Arc::clone(&flag));
        }
        flag
    })
}

/// Installs the SIGINT and SIGTERM handling described above. Idempotent.
pub fn install() {
    let _ = flag();
}

/// True once SIGINT or SIGTERM has been received since [`install`] (it
/// stays true).
pub fn termination_requested() -> bool {
    flag().load(Ordering::Relaxed)
}

/// How often [`stop_when_parent_exits`] looks at the parent.
pub const PARENT_POLL: std::time::Duration = std::time::Duration::from_millis(50);

/// Makes [`termination_requested`] true once the process that started
/// this one has ended, however it ended (a crash and SIGKILL included):
/// a thread looks every [`PARENT_POLL`] whether this process has been
/// handed to another parent. For a service that a host starts for
/// itself, so that it never outlives the host. A parent that has already
/// gone when this is called counts too.
pub fn stop_when_parent_exits() {
    let flag = Arc::clone(flag());
    let parent = std::os::unix::process::parent_id();
    let spawned = std::thread::Builder::new().name("mrldm-parent-watch".into()).spawn(move || loop {
        // Orphans are handed to init (1) or to a subreaper: either way the
        // parent id changes.
        if parent == 1 || std::os::unix::process::parent_id() != parent {
            tracing::info!(parent, "the process that started this one has ended: stopping");
            flag.store(true, Ordering::Relaxed);
            return;
        }
        std::thread::sleep(PARENT_POLL);
    });
    if spawned.is_err() {
        // No thread, no watch: say so rather than run on unwatched.
        tracing::warn!("could not start the parent watch; this process will not stop with its parent");
    }
}
