//! What mrldm's process tests share: a `mrldm serve` child under its own
//! prefix (stopped with SIGTERM and its shared memory released when dropped,
//! also when a test fails), the binaries `cargo test --workspace` built, and
//! the tests' Python venv.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::Duration;

pub use mrldm::process::ChildGuard;
use nix::sys::signal::Signal;

/// The workspace's root folder.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A binary of the workspace, from the target folder of the running test
/// (`target/<profile>/`), as `cargo test --workspace` builds it before any
/// test runs. A clear failure when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe.parent().and_then(Path::parent).expect("the test binary sits in target/<profile>/deps");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is not built: run the tests with `cargo test --workspace`, or `cargo build --bins` first",
        path.display()
    );
    path
}

/// A running service under a test's own prefix.
pub struct Served {
    /// The prefix hosts connect to.
    pub prefix: String,
    child: Option<ChildGuard>,
}

impl Served {
    /// Starts `mrldm serve --wait-mode event` under `mrldmtest_<tag>_<pid>`.
    pub fn start(tag: &str) -> Self {
        Self::start_with(tag, &[])
    }

    /// Like [`Served::start`], with more `mrldm serve` arguments.
    pub fn start_with(tag: &str, args: &[&str]) -> Self {
        let prefix = format!("mrldmtest_{tag}_{}", std::process::id());
        let child = Command::new(bin("mrldm"))
            .args(["serve", "--prefix", &prefix, "--wait-mode", "event", "--exit-with-parent"])
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("mrldm serve starts");
        Self { prefix, child: Some(ChildGuard::new(child)) }
    }

    /// The service's process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, |c| c.id())
    }

    /// Waits for a service that was told to stop by someone else; kills it
    /// after 30 s.
    pub fn wait(&mut self) -> ExitStatus {
        let mut child = self.child.take().expect("waited once");
        match child.wait_for(Duration::from_secs(30)).expect("the service is our child") {
            Some(status) => status,
            None => {
                let status = child.kill().expect("the service is our child");
                self.clean_up();
                status
            }
        }
    }

    /// Freezes the service with SIGSTOP: its ports stay open, it answers
    /// nothing until [`Served::thaw`] (or [`Served::stop`], which thaws first).
    pub fn freeze(&mut self) {
        let child = self.child.as_mut().expect("running");
        child.signal(Signal::SIGSTOP).expect("SIGSTOP to the service");
    }

    /// Lets a frozen service go on (SIGCONT).
    pub fn thaw(&mut self) {
        if let Some(child) = self.child.as_mut() {
            let _ = child.signal(Signal::SIGCONT);
        }
    }

    /// Stops the service with SIGTERM (after a SIGCONT, in case it is
    /// frozen); returns how it exited.
    pub fn stop(&mut self) -> ExitStatus {
        self.thaw();
        let mut child = self.child.take().expect("stopped once");
        let status = child.stop().expect("the service is our child");
        self.clean_up();
        status
    }

    /// Removes what a killed service (or host) left under the prefix.
    fn clean_up(&self) {
        if let Ok(node) = mrldm_shm::channels::node(&self.prefix, "mrldm-test-cleanup") {
            mrldm_shm::channels::cleanup_dead_nodes(&node);
        }
        let _ = mrldm_shm::channels::release_prefix(&self.prefix);
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if self.child.is_some() {
            let _ = self.stop();
        }
    }
}

/// The Python of the tests' venv, with the wire kit (`kits/python`, pinned
/// `iceoryx2`, and `eclipse-zenoh` for its remote module), the SUMO host
/// (`integrations/sumo`, pinned SUMO), the highway-env integration
/// (`integrations/highway`), FMPy (`integrations/fmu/requirements.txt`) and the OSI
/// bindings (`integrations/osmp/requirements.txt`) installed:
/// `$MRLDM_PYTHON` if set (`.ci/run` sets it), else a venv this creates
/// once under `target/pyvenv` (needs `python3` and PyPI).
pub fn python() -> &'static std::path::PathBuf {
    static PYTHON: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PYTHON.get_or_init(|| {
        if let Ok(p) = std::env::var("MRLDM_PYTHON") {
            return PathBuf::from(p);
        }
        let root = root();
        let venv = root.join("target").join("pyvenv");
        let py = venv.join("bin").join("python");
        let ok = |c: &mut Command| c.status().map(|s| s.success()).unwrap_or(false);
        if !py.exists() {
            assert!(ok(Command::new("python3").args(["-m", "venv"]).arg(&venv)), "python3 -m venv failed");
        }
        let installed =
            ok(Command::new(&py).args(["-c", "import mrldm, iceoryx2, zenoh, mrldm_sumo, libsumo, fmpy, osi3, mrldm_highway"]).stderr(Stdio::null()));
        if !installed {
            assert!(
                ok(Command::new(&py)
                    .args(["-m", "pip", "install", "-q", "-c"])
                    .arg(root.join("constraints.txt"))
                    .arg(format!("{}[remote]", root.join("kits/python").display()))
                    .arg(root.join("integrations/sumo"))
                    .arg(root.join("integrations/highway"))
                    .arg("-r")
                    .arg(root.join("integrations/fmu/requirements.txt"))
                    .arg("-r")
                    .arg(root.join("integrations/osmp/requirements.txt"))),
                "pip install -c constraints.txt ./kits/python[remote] ./integrations/sumo ./integrations/highway -r integrations/fmu/requirements.txt -r integrations/osmp/requirements.txt (pinned iceoryx2, zenoh, SUMO, highway-env, FMPy and the OSI bindings from PyPI) failed"
            );
        }
        py
    })
}

/// Agents as the Python test scripts write them (`id, lane, flags, profile,
/// s, d, v, a, length, width`).
pub fn agents_from_json(v: &serde_json::Value) -> Vec<mrldm_wire::AgentState> {
    v.as_array()
        .expect("an array of agents")
        .iter()
        .map(|a| mrldm_wire::AgentState {
            id: a["id"].as_u64().unwrap(),
            lane: a["lane"].as_i64().unwrap() as i32,
            flags: a["flags"].as_u64().unwrap() as u32,
            profile: a["profile"].as_u64().unwrap() as u32,
            s_m: a["s"].as_f64().unwrap(),
            d_m: a["d"].as_f64().unwrap(),
            v_mps: a["v"].as_f64().unwrap(),
            a_mps2: a["a"].as_f64().unwrap(),
            length_m: a["length"].as_f64().unwrap(),
            width_m: a["width"].as_f64().unwrap(),
            reserved: 0,
        })
        .collect()
}

/// A library artifact that cargo built beside the running test binary
/// (`target/<profile>/deps`): `lib<name>.so`, `lib<name>.a` or, for a
/// dependency's, the same with cargo's hash in the name
/// (`lib<name>-<hash>.<ext>`). The newest if several are there. A
/// dev-dependency on the crate makes cargo build it, with every crate type
/// it declares, before any test runs; no nested `cargo build` is needed.
pub fn built_library(name: &str, ext: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let deps = exe.parent().expect("the test binary sits in target/<profile>/deps");
    let plain = format!("lib{name}.{ext}");
    let hashed = format!("lib{name}-");
    let newest = std::fs::read_dir(deps)
        .expect("the deps folder")
        .filter_map(Result::ok)
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n == plain || (n.starts_with(&hashed) && n.ends_with(&format!(".{ext}")))
        })
        .filter_map(|e| Some((e.metadata().ok()?.modified().ok()?, e.path())))
        .max();
    match newest {
        Some((_, path)) => path,
        None => panic!("{plain} is not built in {}: the test needs a dev-dependency on its crate", deps.display()),
    }
}

/// A folder for what tests build (executables, packed FMUs):
/// `target/<profile>/test-scratch/<what>`, under the target folder so that
/// `cargo clean` removes it and nothing is left elsewhere.
pub fn scratch(what: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>/deps").join("test-scratch").join(what);
    std::fs::create_dir_all(&dir).expect("the scratch folder");
    dir
}

/// A test that cannot set itself up here (no network namespaces, say):
/// under CI (`CI=true`, as `.ci/run` runs) that is a failure, so nothing is
/// skipped silently; elsewhere it prints `SKIPPED: <reason>` and the caller
/// returns.
pub fn cannot_run(reason: &str) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("cannot run under CI: {reason}");
    }
    eprintln!("SKIPPED: {reason}");
}

/// An example of the package under test, as `cargo test` builds them
/// (`target/<profile>/examples/<name>`).
pub fn example(name: &str) -> PathBuf {
    bin(&format!("examples/{name}"))
}

/// The control for a deadline check: how long sleeping `deadline` takes on
/// this machine now (the longest of two sleeps). A busy machine delays a
/// sleep as much as a step's wait, so a check against it holds on an idle
/// and on a loaded machine alike, where a fixed slack fails on the second.
pub fn sleep_control(deadline: std::time::Duration) -> std::time::Duration {
    (0..2)
        .map(|_| {
            let t = std::time::Instant::now();
            std::thread::sleep(deadline);
            t.elapsed()
        })
        .max()
        .unwrap_or(deadline)
}

/// A deadline check against a control measured in the same run: a call
/// given `deadline` returned within it if it took at most 1.5 times what
/// sleeping `deadline` takes here ([`sleep_control`]). The control is
/// measured when the check is made and again, at the moment, before a
/// call is called late (the machine may have become busier since).
pub struct DeadlineCheck {
    deadline: std::time::Duration,
    control: std::time::Duration,
}

impl DeadlineCheck {
    /// A check for calls given `deadline`; measures the control.
    pub fn new(deadline: std::time::Duration) -> Self {
        DeadlineCheck { deadline, control: sleep_control(deadline) }
    }

    /// Asserts that a call (named `what` in the message) that took `took`
    /// kept the deadline, and, when it `timed_out`, that it did not give
    /// up before it.
    pub fn check(&mut self, what: &str, took: std::time::Duration, timed_out: bool) {
        let deadline = self.deadline;
        if timed_out {
            assert!(took >= deadline, "{what}: gave up after {took:?}, before its {deadline:?} deadline");
        }
        if took.as_secs_f64() <= 1.5 * self.control.as_secs_f64() {
            return;
        }
        self.control = self.control.max(sleep_control(deadline));
        let control = self.control;
        assert!(
            took.as_secs_f64() <= 1.5 * control.as_secs_f64(),
            "{what}: took {took:?} with a {deadline:?} deadline, where sleeping {deadline:?} took {control:?}"
        );
    }
}
