//! No function outside the tests is longer than 80 lines, counted from its `fn` line
//! to its closing brace inclusive. Found line by line, as the review's scan finds
//! them: a `fn` item (with `pub`, `pub(…)`, `const`, `async`, `unsafe` as may be)
//! whose line does not end in `;`, closed by the first later line that is only a `}`
//! at the `fn` line's indentation. Skipped: `target`, `.git`, every `tests`
//! directory, everything after a file's first `#[cfg(test)]` line, and the bodies of
//! `macro_rules!` (their one-line `fn`s close on their own line, which the scan does
//! not see, so it would measure them to some later brace).

use kestrel_tests::repo_root;
use std::path::{Path, PathBuf};

const MAX_LINES: usize = 80;

/// A function over [`MAX_LINES`]: its 1-based line, name and length in lines.
#[derive(Debug, PartialEq)]
struct LongFn {
    line: usize,
    name: String,
    lines: usize,
}

/// Every `.rs` file under `dir`, in name order, less the skipped directories.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap_or_else(|e| panic!("{}: {e}", dir.display())))
        .collect();
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let (path, name) = (e.path(), e.file_name());
        let kind = e.file_type().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if kind.is_dir() {
            if !matches!(name.to_str(), Some("target" | ".git" | "tests")) {
                sources(&path, out);
            }
        } else if kind.is_file() && path.extension().is_some_and(|x| x == "rs") {
            out.push(path);
        }
    }
}

/// The name of the `fn` item `line` opens with a body, and the line's indentation.
fn fn_item(line: &str) -> Option<(usize, &str)> {
    let rest = line.trim_start();
    let indent = line.len() - rest.len();
    let mut r = rest;
    // `pub ` or `pub(…) `, when it is one.
    if let Some(after) = r.strip_prefix("pub") {
        let after = match after.strip_prefix('(') {
            Some(inner) => inner.find(')').map(|k| &inner[k + 1..]),
            None => Some(after),
        };
        if let Some(after) = after.and_then(|a| a.strip_prefix(' ')) {
            r = after;
        }
    }
    for q in ["const ", "async ", "unsafe "] {
        r = r.strip_prefix(q).unwrap_or(r);
    }
    let r = r.strip_prefix("fn ")?;
    let end = r.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(r.len());
    if end == 0 || line.trim_end().ends_with(';') {
        return None;
    }
    Some((indent, &r[..end]))
}

/// `{` minus `}` on a line, outside string and char literals and `//` comments;
/// `in_str` carries a string literal open at the end of the line to the next.
fn brace_balance(line: &str, in_str: &mut bool) -> (i64, bool) {
    let (mut balance, mut any) = (0, false);
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        if *in_str {
            match c {
                '\\' => {
                    chars.next();
                }
                '"' => *in_str = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => *in_str = true,
            '/' if chars.peek() == Some(&'/') => break,
            // '{' and '}' as char literals (a lifetime has no closing quote).
            '\'' => {
                let mut ahead = chars.clone();
                if matches!(ahead.next(), Some('{' | '}')) && ahead.next() == Some('\'') {
                    chars.next();
                    chars.next();
                }
            }
            '{' => {
                balance += 1;
                any = true;
            }
            '}' => {
                balance -= 1;
                any = true;
            }
            _ => {}
        }
    }
    (balance, any)
}

/// Whether a line (less any `#[…]` attributes before it) starts a `macro_rules!`.
fn opens_macro_rules(line: &str) -> bool {
    let mut r = line.trim_start();
    while let Some(after) = r.strip_prefix("#[") {
        let Some(k) = after.find(']') else { return false };
        r = after[k + 1..].trim_start();
    }
    r.starts_with("macro_rules!")
}

/// Per line: whether it is part of a `macro_rules!` item (from its first line to
/// the brace that closes it).
fn macro_rules_lines(lines: &[&str]) -> Vec<bool> {
    let mut inside = Vec::with_capacity(lines.len());
    // Some((depth, opened)): in a macro_rules! item, its brace depth and whether its
    // body has opened yet.
    let mut state: Option<(i64, bool)> = None;
    let mut in_str = false;
    for l in lines {
        if state.is_none() && !in_str && opens_macro_rules(l) {
            state = Some((0, false));
        }
        inside.push(state.is_some());
        let (balance, any) = brace_balance(l, &mut in_str);
        if let Some((depth, opened)) = state.as_mut() {
            *depth += balance;
            *opened |= any;
            if *opened && *depth <= 0 {
                state = None;
            }
        }
    }
    inside
}

/// The functions of one file's source over [`MAX_LINES`].
fn long_functions(src: &str) -> Vec<LongFn> {
    let all: Vec<&str> = src.split('\n').collect();
    let end = all.iter().position(|l| l.trim_start().starts_with("#[cfg(test)]")).unwrap_or(all.len());
    let lines = &all[..end];
    let in_macro = macro_rules_lines(lines);
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let Some((indent, name)) = fn_item(l).filter(|_| !in_macro[i]) else { continue };
        let closes = |m: &&&str| {
            let t = m.trim_start();
            m.len() - t.len() == indent && t.trim_end() == "}"
        };
        // As the scan counts: a function never closed runs to the end of the file.
        let j = all[i + 1..].iter().position(|m| closes(&m)).map_or(all.len(), |k| i + 1 + k);
        let n = j - i + 1;
        if n > MAX_LINES {
            out.push(LongFn { line: i + 1, name: name.to_string(), lines: n });
        }
    }
    out
}

#[test]
fn no_function_outside_tests_is_longer_than_80_lines() {
    let root = repo_root();
    let mut files = Vec::new();
    sources(&root, &mut files);
    assert!(files.len() > 50, "found only {} source files under {}", files.len(), root.display());
    let mut long = Vec::new();
    for p in &files {
        let src = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        for f in long_functions(&src) {
            let rel = p.strip_prefix(&root).unwrap_or(p);
            long.push(format!("{}:{}: fn {} is {} lines", rel.display(), f.line, f.name, f.lines));
        }
    }
    assert!(long.is_empty(), "functions longer than {MAX_LINES} lines (split them into helpers that say what they do):\n{}", long.join("\n"));
}

/// A function of `body` lines between its `fn` line and its closing brace.
fn function(indent: &str, head: &str, body: usize) -> String {
    let mut s = format!("{indent}{head} {{\n");
    for k in 0..body {
        s += &format!("{indent}    let _x{k} = {k};\n");
    }
    s + indent + "}\n"
}

#[test]
fn a_function_over_80_lines_is_found_and_one_of_80_is_not() {
    let src = function("", "fn fits()", 78) + &function("    ", "pub(crate) unsafe fn too_long(&self) -> u32", 79);
    assert_eq!(long_functions(&src), [LongFn { line: 81, name: "too_long".into(), lines: 81 }]);
    let unclosed = "pub fn never_closed() {\n".to_string() + &"    x();\n".repeat(85);
    assert_eq!(long_functions(&unclosed).len(), 1);
}

#[test]
fn macro_rules_bodies_declarations_and_test_modules_are_not_measured() {
    let in_macro = "#[macro_export]\nmacro_rules! m {\n    ($t:ty) => {\n        impl X for $t {\n            fn one(&self) -> u8 { b'{' as u8 }\n        }\n    };\n}\n";
    let decl = "trait T {\n    fn declared(&self);\n}\n";
    let tests = "#[cfg(test)]\nmod tests {\n".to_string() + &function("    ", "fn long_test()", 100) + "}\n";
    let src = in_macro.to_string() + &"const A: u8 = 0;\n".repeat(100) + decl + &tests;
    assert_eq!(long_functions(&src), []);
    // The same one-liner outside a macro is measured the scan's way: to a later brace.
    let outside = "fn one(&self) -> u8 { 1 }\n".to_string() + &"const A: u8 = 0;\n".repeat(100) + "}\n";
    assert_eq!(long_functions(&outside).len(), 1);
    // A macro ends at its closing brace: what follows is measured again.
    let after = in_macro.to_string() + &function("", "fn after()", 90);
    assert_eq!(long_functions(&after).len(), 1);
}
