//! A child process that is stopped on every path out: SIGTERM, a grace
//! period, then SIGKILL. The command line's services (`demo`, `bench`),
//! the tests' processes and the examples' all go through it.

use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

/// How long a child gets to exit after SIGTERM before it is killed, unless
/// [`ChildGuard::with_grace`] says otherwise.
pub const GRACE: Duration = Duration::from_secs(10);

/// Owns a child; stops it when dropped.
#[derive(Debug)]
pub struct ChildGuard {
    child: Child,
    grace: Duration,
}

impl ChildGuard {
    /// Guards `child`, with the default grace period.
    pub fn new(child: Child) -> Self {
        Self::with_grace(child, GRACE)
    }

    /// Guards `child`; on stop it gets `grace` to exit after SIGTERM.
    pub fn with_grace(child: Child, grace: Duration) -> Self {
        Self { child, grace }
    }

    /// The child's process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// The child itself (to take its pipes, say).
    pub fn child_mut(&mut self) -> &mut Child {
        &mut self.child
    }

    /// Sends `signal` (SIGSTOP, SIGCONT, ...) unless the child has exited.
    pub fn signal(&mut self, signal: Signal) -> std::io::Result<()> {
        if self.child.try_wait()?.is_some() {
            return Ok(());
        }
        let pid = i32::try_from(self.child.id()).map_err(std::io::Error::other)?;
        // Our own child, not reaped yet (try_wait above): the pid is its.
        kill(Pid::from_raw(pid), signal).map_err(std::io::Error::from)
    }

    /// Its exit status if it has exited, without waiting.
    pub fn try_wait(&mut self) -> std::io::Result<Option<ExitStatus>> {
        self.child.try_wait()
    }

    /// Waits up to `limit` for it to exit by itself; `None` if it has not.
    pub fn wait_for(&mut self, limit: Duration) -> std::io::Result<Option<ExitStatus>> {
        let end = Instant::now() + limit;
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(Some(status));
            }
            if Instant::now() >= end {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Sends SIGTERM and waits up to the grace period; kills it after that.
    pub fn stop(&mut self) -> std::io::Result<ExitStatus> {
        if let Some(status) = self.child.try_wait()? {
            return Ok(status);
        }
        let _ = self.signal(Signal::SIGTERM);
        match self.wait_for(self.grace)? {
            Some(status) => Ok(status),
            None => self.kill(),
        }
    }

    /// Kills it now (SIGKILL) and reaps it.
    pub fn kill(&mut self) -> std::io::Result<ExitStatus> {
        if let Some(status) = self.child.try_wait()? {
            return Ok(status);
        }
        self.child.kill()?;
        self.child.wait()
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}
