//! What the README shows is what the project compiles: its Rust snippet is
//! taken from `examples/host.rs`, which `cargo test` builds.

use std::path::PathBuf;

#[test]
fn the_readme_rust_snippet_is_the_example_hosts() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let example = std::fs::read_to_string(root.join("examples/host.rs")).unwrap();
    let snippet = readme.split("```rust\n").nth(1).and_then(|s| s.split("```").next()).expect("a Rust snippet");
    let mut checked = 0;
    for line in snippet.lines() {
        // The code of each line, without the snippet's own comments and
        // what a match arm does (the example's arms do more).
        let code = line.split("/*").next().unwrap_or("").split("=>").next().unwrap_or("").trim();
        if code.trim_matches(|c| c == '{' || c == '}' || c == ' ').is_empty() {
            continue;
        }
        assert!(example.contains(code), "README line {line:?} is not in examples/host.rs");
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} lines checked");
}
