//! The README's table of layers against the workspace as cargo sees it:
//! every crate on one row, in a folder named after it, and every
//! dependency (dev-dependencies aside) on a row below.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One row of the table: its position from the top, folder and crate.
struct Row {
    index: usize,
    folder: String,
    name: String,
}

/// The rows of the fenced block after the README's "Layout and
/// architecture" heading. A row starting with a layer's name has it as its
/// first column; the folder and the crate follow.
fn readme_rows(readme: &str) -> Vec<Row> {
    let section = readme.split("## Layout and architecture").nth(1).expect("the README has the section");
    let block = section.split("```text\n").nth(1).and_then(|b| b.split("```").next()).expect("a text block");
    block
        .lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(index, line)| {
            let words: Vec<&str> = line.split_whitespace().collect();
            let at = if line.starts_with(' ') { 0 } else { 1 };
            assert!(words.len() > at + 1, "row {line:?}: expected [layer] folder crate job");
            Row { index, folder: words[at].to_string(), name: words[at + 1].to_string() }
        })
        .collect()
}

/// The name a crate in `folder` must have: `mrldm` for the command line in
/// `src`, `mrldm-<x>` for a folder whose last part is `<x>`.
fn expected_name(folder: &str) -> String {
    match folder.rsplit('/').next() {
        Some("src") => "mrldm".into(),
        Some(x) => format!("mrldm-{x}"),
        None => unreachable!("rsplit gives at least one part"),
    }
}

#[test]
fn the_readme_table_of_layers_is_the_workspace() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let rows = readme_rows(&readme);
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(&root)
        .output()
        .unwrap();
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let packages = meta["packages"].as_array().unwrap();

    // Rust crates are the rows whose folder holds a Cargo.toml; the others
    // (the Python kit and the SUMO host) must at least exist.
    let mut row_of: HashMap<&str, &Row> = HashMap::new();
    for row in &rows {
        let dir = if row.folder == "src" { root.clone() } else { root.join(&row.folder) };
        assert!(dir.is_dir(), "row {:?}: no folder {}", row.name, row.folder);
        if dir.join("Cargo.toml").is_file() {
            assert_eq!(row.name, expected_name(&row.folder), "the crate in {} is misnamed", row.folder);
            assert!(row_of.insert(&row.name, row).is_none(), "{} is on two rows", row.name);
        }
    }
    for p in packages {
        let name = p["name"].as_str().unwrap();
        let row = row_of.get(name).unwrap_or_else(|| panic!("{name} is not in the README's table"));
        let dir = Path::new(p["manifest_path"].as_str().unwrap()).parent().unwrap();
        let want = if row.folder == "src" { root.clone() } else { root.join(&row.folder) };
        assert_eq!(dir, want, "{name} lives in {}, the table says {}", dir.display(), row.folder);
        for dep in p["dependencies"].as_array().unwrap() {
            let (dep_name, kind) = (dep["name"].as_str().unwrap(), dep["kind"].as_str());
            let Some(dep_row) = row_of.get(dep_name) else { continue };
            if kind == Some("dev") {
                continue;
            }
            assert!(
                dep_row.index > row.index,
                "{name} (row {}) uses {dep_name} (row {}): a crate uses only crates on rows below",
                row.index,
                dep_row.index
            );
        }
    }
    assert_eq!(row_of.len(), packages.len(), "a row names a crate the workspace lacks");
}

/// The crates `cargo tree` finds under `package`'s normal dependencies
/// (default features), each name once.
fn dependency_graph(package: &str) -> Vec<String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["tree", "--offline", "-p", package, "-e", "normal", "--prefix", "none", "--format", "{p}"])
        .current_dir(&root)
        .output()
        .unwrap();
    assert!(out.status.success(), "cargo tree -p {package}: {}", String::from_utf8_lossy(&out.stderr));
    let mut names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect();
    names.sort();
    names.dedup();
    names
}

#[test]
fn the_contract_the_engine_and_the_fmus_link_no_transport() {
    for package in ["mrldm-wire", "mrldm-model", "mrldm-engine", "mrldm-fmu", "mrldm-osmp"] {
        let graph = dependency_graph(package);
        assert!(graph.iter().any(|n| n == package), "{package}: {graph:?}");
        for transport in ["iceoryx2", "zenoh", "mrldm-shm", "mrldm-zenoh"] {
            assert!(!graph.iter().any(|n| n == transport), "{package} depends on {transport}");
        }
    }
    // The shared-memory transport is where iceoryx2 is, and the FMU's
    // service mode brings it in only when asked for.
    assert!(dependency_graph("mrldm-shm").iter().any(|n| n == "iceoryx2"));
}
