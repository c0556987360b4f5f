//! ARCHITECTURE.md's worked examples are the code that compiles: every ```rust block
//! marked `<!-- compiled: PATH -->` must appear in PATH as written (less the
//! markdown's indentation), so the walk-through cannot drift from the code.

use kestrel_tests::repo_root;

/// (path, code) of every marked block.
fn compiled_blocks(doc: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut lines = doc.lines();
    while let Some(l) = lines.next() {
        let Some(path) = l.trim().strip_prefix("<!-- compiled: ").and_then(|r| r.strip_suffix(" -->")) else { continue };
        let fence = lines.next().expect("a code block follows the marker");
        assert_eq!(fence.trim(), "```rust", "the marker of {path} is followed by a rust block");
        let indent = fence.len() - fence.trim_start().len();
        let mut code = Vec::new();
        for l in lines.by_ref() {
            if l.trim() == "```" {
                break;
            }
            code.push(l.get(indent..).unwrap_or("").to_string());
        }
        out.push((path.to_string(), code.join("\n")));
    }
    out
}

#[test]
fn the_architecture_walk_through_is_code_that_compiles() {
    let doc = std::fs::read_to_string(repo_root().join("ARCHITECTURE.md")).unwrap();
    let blocks = compiled_blocks(&doc);
    assert!(!blocks.is_empty(), "ARCHITECTURE.md marks no compiled example");
    for (path, code) in blocks {
        let src = std::fs::read_to_string(repo_root().join(&path)).unwrap_or_else(|e| panic!("{path}: {e}"));
        assert!(src.contains(&code), "ARCHITECTURE.md's example is not in {path} as written:\n{code}");
    }
}

#[test]
fn a_block_that_differs_from_its_file_is_found() {
    let doc = "<!-- compiled: x -->\n   ```rust\n   fn a() {}\n   ```\n";
    assert_eq!(compiled_blocks(doc), vec![("x".to_string(), "fn a() {}".to_string())]);
}
