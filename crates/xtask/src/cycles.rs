//! `cargo xtask cycles`: finds import circles between the top-level modules of every crate.
//!
//! A crate's top-level modules are the `mod NAME;` of its `lib.rs` (or `main.rs`); module `M` is
//! the file `src/M.rs` and every file under `src/M/`. `M` imports `N` when one of its files
//! names `crate::N` (in a `use` or inline, `crate::{N, ..}` included), `super::N` from a
//! top-level file, or an item that the crate root re-exports from `N` (`pub use N::Item`), so
//! that a circle hidden behind `lib.rs` re-exports counts too. Test code (`#[cfg(test)] mod
//! tests` blocks and `tests.rs` files) is left out: tests may reach anywhere. Comments are
//! ignored; strings are not parsed, so a path quoted in a string counts (none does today).

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// Each crate's circles, as the modules along each (the first repeated at the end).
pub(crate) fn find(crates: &Path) -> std::io::Result<Vec<(String, Vec<String>)>> {
    let mut out = Vec::new();
    let mut dirs: Vec<PathBuf> = fs::read_dir(crates)?.flatten().map(|e| e.path()).collect();
    dirs.sort();
    for dir in dirs {
        let src = dir.join("src");
        let root = [src.join("lib.rs"), src.join("main.rs")].into_iter().find(|p| p.is_file());
        let Some(root) = root else { continue };
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let graph = graph(&src, &root)?;
        for cycle in cycles(&graph) {
            out.push((name.clone(), cycle));
        }
    }
    Ok(out)
}

/// The crate's module graph: each top-level module and the modules it imports.
fn graph(src: &Path, root: &Path) -> std::io::Result<BTreeMap<String, BTreeSet<String>>> {
    let root_text = code(&fs::read_to_string(root)?);
    let modules = modules(&root_text);
    let reexports = reexports(&root_text, &modules);
    let mut graph = BTreeMap::new();
    for m in &modules {
        let mut edges = BTreeSet::new();
        for (file, top_level) in files(src, m)? {
            let text = code(&fs::read_to_string(&file)?);
            for target in targets(&text, top_level) {
                let to =
                    if modules.contains(&target) { Some(target) } else { reexports.get(&target).cloned() };
                if let Some(to) = to.filter(|t| t != m) {
                    edges.insert(to);
                }
            }
        }
        graph.insert(m.clone(), edges);
    }
    Ok(graph)
}

/// `text` without comments and without its test module.
fn code(text: &str) -> String {
    let mut out = String::new();
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        let t = line.trim_start();
        let test_module = lines
            .peek()
            .map(|n| n.trim_start())
            .is_some_and(|n| n.starts_with("mod tests {") || n.starts_with("mod tests;"));
        if t.starts_with("#[cfg(") && t.contains("test") && test_module {
            break;
        }
        out.push_str(line.split("//").next().unwrap_or(""));
        out.push('\n');
    }
    out
}

/// The `mod NAME;` declarations of a crate root.
fn modules(root: &str) -> BTreeSet<String> {
    root.lines()
        .filter_map(|l| {
            let l = l.trim();
            let l = l.strip_prefix("pub(crate) ").or_else(|| l.strip_prefix("pub ")).unwrap_or(l);
            let name = l.strip_prefix("mod ")?.strip_suffix(';')?;
            Some(name.trim().to_string())
        })
        .collect()
}

/// The items a crate root re-exports, each with the module it comes from.
fn reexports(root: &str, modules: &BTreeSet<String>) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for stmt in root.split(';') {
        let s = stmt.trim();
        let Some(path) = s.strip_prefix("pub use ").or_else(|| s.strip_prefix("pub(crate) use ")) else {
            continue;
        };
        let Some((module, rest)) = path.split_once("::") else { continue };
        if !modules.contains(module.trim()) {
            continue;
        }
        let rest = rest.replace(['{', '}', '\n'], ",");
        for item in rest.split(',') {
            // `a::b::Item`, `Item as Other`: the name the root exports.
            let last = item.split("::").last().unwrap_or("").trim();
            let name = last.rsplit(" as ").next().unwrap_or(last).trim();
            if !name.is_empty() && name != "*" && name != "self" {
                out.insert(name.to_string(), module.trim().to_string());
            }
        }
    }
    out
}

/// The files of module `m`, each with whether it is the top-level file `src/m.rs`.
fn files(src: &Path, m: &str) -> std::io::Result<Vec<(PathBuf, bool)>> {
    let mut out = Vec::new();
    let file = src.join(format!("{m}.rs"));
    if file.is_file() {
        out.push((file, true));
    }
    let mut stack = vec![src.join(m)];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs")
                && p.file_name().is_some_and(|n| n != "tests.rs")
            {
                out.push((p, false));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The first path segments after `crate::` (and `super::` in a top-level file) in `text`.
fn targets(text: &str, top_level: bool) -> Vec<String> {
    let mut out = Vec::new();
    let mut prefixes = vec!["crate::"];
    if top_level {
        prefixes.push("super::");
    }
    for prefix in prefixes {
        let mut rest = text;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().next_back();
            rest = &rest[i + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue;
            }
            if let Some(group) = rest.strip_prefix('{') {
                out.extend(group_heads(group));
            } else {
                out.push(ident(rest));
            }
        }
    }
    out.retain(|t| !t.is_empty());
    out
}

/// The leading identifier of `s`.
fn ident(s: &str) -> String {
    s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect()
}

/// The first segment of each path of a `{a, b::c, d::{e, f}}` group (`s` starts after `{`).
fn group_heads(s: &str) -> Vec<String> {
    let (mut out, mut depth, mut start) = (Vec::new(), 0usize, true);
    for (i, c) in s.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => break,
            '}' => depth -= 1,
            ',' if depth == 0 => start = true,
            c if start && !c.is_whitespace() => {
                out.push(ident(&s[i..]));
                start = false;
            }
            _ => {}
        }
    }
    out
}

/// Every circle of `graph`, found by depth-first search.
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    fn visit(
        u: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
        out: &mut Vec<Vec<String>>,
    ) {
        state.insert(u.to_string(), 1);
        stack.push(u.to_string());
        for v in graph.get(u).into_iter().flatten() {
            match state.get(v) {
                Some(1) => {
                    let at = stack.iter().position(|s| s == v).unwrap_or(0);
                    let mut c = stack[at..].to_vec();
                    c.push(v.clone());
                    out.push(c);
                }
                Some(_) => {}
                None => visit(v, graph, state, stack, out),
            }
        }
        stack.pop();
        state.insert(u.to_string(), 2);
    }
    let (mut state, mut out) = (BTreeMap::new(), Vec::new());
    for u in graph.keys() {
        if !state.contains_key(u) {
            visit(u, graph, &mut state, &mut Vec::new(), &mut out);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_crate_of_the_workspace_has_an_import_circle() {
        let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let found = find(&crates).unwrap();
        assert!(found.is_empty(), "import circles (crate: modules): {found:?}");
    }

    #[test]
    fn a_circle_through_a_root_reexport_is_found() {
        let dir = std::env::temp_dir().join(format!("pgvl-cycles-{}", std::process::id()));
        let src = dir.join("demo").join("src");
        fs::create_dir_all(src.join("b")).unwrap();
        fs::write(src.join("lib.rs"), "mod a;\nmod b;\nmod c;\npub use b::{Thing, other::Deep as Alias};\n")
            .unwrap();
        // a → b through the re-export, b → a in a submodule's file, c alone (its test is skipped).
        fs::write(src.join("a.rs"), "use crate::Alias; // crate::c in a comment\n").unwrap();
        fs::write(src.join("b").join("x.rs"), "pub fn f() { crate::a::g() }\n").unwrap();
        fs::write(src.join("c.rs"), "#[cfg(test)]\nmod tests {\n    use crate::a::g;\n}\n").unwrap();
        let found = find(&dir).unwrap();
        fs::remove_dir_all(&dir).unwrap();
        assert_eq!(found, vec![("demo".to_string(), vec!["a".into(), "b".into(), "a".into()])]);
    }
}
