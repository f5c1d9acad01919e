//! Stamps the `mrldm` binary with the commit it was built from, for
//! `mrldm --version`: `git rev-parse` of the checkout, `$MRLDM_COMMIT` when
//! set (a build from a source archive), else `unknown`.

use std::path::Path;
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-env-changed=MRLDM_COMMIT");
    let commit = std::env::var("MRLDM_COMMIT").ok().filter(|c| !c.is_empty()).or_else(git_commit);
    println!("cargo:rustc-env=MRLDM_COMMIT={}", commit.as_deref().unwrap_or("unknown"));
    // Built again when the checkout moves to another commit.
    let git = Path::new(".git");
    if git.is_dir() {
        println!("cargo:rerun-if-changed=.git/HEAD");
        if let Ok(head) = std::fs::read_to_string(git.join("HEAD")) {
            if let Some(reference) = head.trim().strip_prefix("ref: ") {
                println!("cargo:rerun-if-changed=.git/{reference}");
            }
        }
        println!("cargo:rerun-if-changed=.git/packed-refs");
    }
}

/// The short hash of the checkout's HEAD (uncommitted changes are not
/// marked: the build would not notice them change).
fn git_commit() -> Option<String> {
    let out = Command::new("git").args(["rev-parse", "--short=12", "HEAD"]).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string()).filter(|h| !h.is_empty())
}
