//! What the tests of this binary share: the workspace's test kit
//! (`mrldm-testkit`) and an FMU driven through its C functions.

// Each test module uses a part of it.
#![allow(dead_code)]

pub mod fmu;

pub use mrldm_testkit::*;

use std::ffi::OsStr;
use std::io::Write;
use std::process::{Command, Output, Stdio};

/// The `mrldm` binary of this build.
pub const MRLDM: &str = env!("CARGO_BIN_EXE_mrldm");

/// Runs `mrldm` with `args`, `stdin` on its standard input (none: an empty
/// one), and waits for it.
pub fn mrldm<I: IntoIterator<Item = S>, S: AsRef<OsStr>>(args: I, stdin: Option<&str>) -> Output {
    let mut child = Command::new(MRLDM)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mrldm starts");
    let mut pipe = child.stdin.take().expect("stdin is piped");
    // A command that exits without reading closes the pipe: not an error here.
    let _ = pipe.write_all(stdin.unwrap_or("").as_bytes());
    drop(pipe);
    child.wait_with_output().expect("mrldm is our child")
}

/// Runs `mrldm` with `args`: `Ok(stdout)` if it succeeded, else `Err(stderr)`.
pub fn mrldm_result<I: IntoIterator<Item = S>, S: AsRef<OsStr>>(args: I) -> Result<Vec<u8>, String> {
    let out = mrldm(args, None);
    if out.status.success() {
        Ok(out.stdout)
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}
