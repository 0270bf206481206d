//! `cargo xtask module-cycles`: the import graph between the top-level modules of each crate,
//! and any cycle in it. A cycle means two modules are one concept or one holds a piece of the
//! other; the layout rule is that none exists.
//!
//! The graph is read from the source text: a module depends on another when its non-test code
//! names `crate::other` (alone or in a `crate::{other::...}` list). Comments and
//! `#[cfg(test)]` tails are skipped; re-exports from `lib.rs` count as the crate root, which
//! every module may use.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::Context;

/// Top-level modules of one crate and the modules each one imports.
pub type Graph = BTreeMap<String, BTreeSet<String>>;

/// The import graph of the crate whose `src` folder is `src`.
pub fn crate_graph(src: &Path) -> anyhow::Result<Graph> {
    let mut graph = Graph::new();
    for file in rust_files(src)? {
        let rel = file.strip_prefix(src).unwrap_or(&file);
        let Some(top) = rel.components().next() else {
            continue;
        };
        let top = top
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        if top == "lib" || top == "main" {
            continue;
        }
        let text = std::fs::read_to_string(&file)
            .with_context(|| format!("reading {}", file.display()))?;
        let deps = graph.entry(top.clone()).or_default();
        for dep in imported_modules(&text) {
            if dep != top {
                deps.insert(dep);
            }
        }
    }
    let names: BTreeSet<String> = graph.keys().cloned().collect();
    for deps in graph.values_mut() {
        deps.retain(|d| names.contains(d));
    }
    Ok(graph)
}

fn rust_files(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let path = entry?.path();
        if path.is_dir() {
            out.extend(rust_files(&path)?);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

/// Modules named after `crate::` in the non-test, non-comment code of one file.
fn imported_modules(text: &str) -> BTreeSet<String> {
    let code: String = text
        .lines()
        .take_while(|l| l.trim() != "#[cfg(test)]")
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let ident = |s: &str| -> Option<String> {
        let name: String = s
            .chars()
            .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_')
            .collect();
        // Only `module::...` paths: a bare lower-case item is a function of the crate root.
        (!name.is_empty() && s[name.len()..].starts_with("::")).then_some(name)
    };
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + "crate::".len()..];
        if let Some(list) = rest.strip_prefix('{') {
            let list = &list[..list.find('}').unwrap_or(list.len())];
            out.extend(list.split(',').filter_map(|item| ident(item.trim())));
        } else if let Some(name) = ident(rest) {
            out.insert(name);
        }
    }
    out
}

/// Every strongly connected group of two or more modules (each one is a cycle).
pub fn cycles(graph: &Graph) -> Vec<Vec<String>> {
    // Two modules are in one cycle when each reaches the other.
    let reach = |from: &str| -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.to_string()];
        while let Some(m) = stack.pop() {
            for d in graph.get(&m).into_iter().flatten() {
                if seen.insert(d.clone()) {
                    stack.push(d.clone());
                }
            }
        }
        seen
    };
    let reaches: BTreeMap<&String, BTreeSet<String>> =
        graph.keys().map(|m| (m, reach(m))).collect();
    let mut groups: Vec<Vec<String>> = Vec::new();
    for m in graph.keys() {
        if !reaches[m].contains(m) || groups.iter().any(|g| g.contains(m)) {
            continue;
        }
        let group: Vec<String> = graph
            .keys()
            .filter(|o| reaches[m].contains(*o) && reaches[*o].contains(m))
            .cloned()
            .collect();
        groups.push(group);
    }
    groups
}

/// Prints each crate's cycles (none expected); fails when there is one.
pub fn run(workspace: &Path) -> anyhow::Result<()> {
    let mut found = Vec::new();
    let crates = workspace.join("crates");
    for entry in
        std::fs::read_dir(&crates).with_context(|| format!("listing {}", crates.display()))?
    {
        let src = entry?.path().join("src");
        if !src.is_dir() {
            continue;
        }
        for group in cycles(&crate_graph(&src)?) {
            found.push(format!("{}: {}", src.display(), group.join(" <-> ")));
        }
    }
    if found.is_empty() {
        println!("no import cycles between the modules of any crate");
        Ok(())
    } else {
        anyhow::bail!("import cycles:\n{}", found.join("\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_a_cycle_and_ignores_comments_and_tests() {
        let a = "use crate::b::X;\n// crate::c::Y in a comment\n#[cfg(test)]\nmod tests { use crate::c::Z; }";
        let b = "use crate::{a::W, Root};\nfn f() { crate::helper(); }";
        assert_eq!(imported_modules(a), BTreeSet::from(["b".to_string()]));
        assert_eq!(imported_modules(b), BTreeSet::from(["a".to_string()]));
        let graph: Graph = [
            ("a".to_string(), BTreeSet::from(["b".to_string()])),
            ("b".to_string(), BTreeSet::from(["a".to_string()])),
            ("c".to_string(), BTreeSet::from(["a".to_string()])),
        ]
        .into();
        assert_eq!(cycles(&graph), vec![vec!["a".to_string(), "b".to_string()]]);
    }

    /// The layout rule, checked on the workspace itself.
    #[test]
    fn no_crate_of_the_workspace_has_an_import_cycle() {
        let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        run(&workspace).unwrap();
    }
}
