//! Ground truth stays in the simulator: the robot's crates cannot reach it. Read from
//! Cargo.lock, the robot's core (`conav-robot`), its Zenoh edge (`conav-bus`) and its device
//! drivers (`conav-drivers`) do not depend on the simulator (`conav-sim`), directly or
//! through anything else, so no code the robot runs can name the scenario's geometry or the
//! true pose. And within every crate, no file imports a file that imports it, directly or
//! round a loop: read from each file's `use` items and inline paths.

use std::collections::{BTreeMap, BTreeSet};

/// Each locked package's name and the names of its dependencies.
fn lock_graph() -> BTreeMap<String, Vec<String>> {
    let lock = include_str!("../Cargo.lock");
    let mut graph = BTreeMap::new();
    for block in lock.split("[[package]]").skip(1) {
        let name = block
            .lines()
            .find_map(|l| l.strip_prefix("name = \""))
            .map(|n| n.trim_end_matches('"').to_owned())
            .unwrap_or_default();
        let deps = block
            .split_once("dependencies = [")
            .map(|(_, rest)| rest.split(']').next().unwrap_or(""))
            .unwrap_or("")
            .split(',')
            .filter_map(|d| d.trim().trim_matches('"').split(' ').next())
            .filter(|d| !d.is_empty())
            .map(str::to_owned)
            .collect();
        graph.insert(name, deps);
    }
    graph
}

/// Everything `from` reaches in `graph` (itself only round a loop).
fn reachable<K: Ord + Clone, C>(graph: &BTreeMap<K, C>, from: &K) -> BTreeSet<K>
where
    for<'a> &'a C: IntoIterator<Item = &'a K>,
{
    let mut seen = BTreeSet::new();
    let mut todo = vec![from.clone()];
    while let Some(p) = todo.pop() {
        for d in graph.get(&p).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

#[test]
fn the_robot_cannot_reach_the_simulator() {
    let graph = lock_graph();
    assert!(
        reachable(&graph, &"conav".to_owned()).contains("conav-sim"),
        "the lock file was read: the command line uses the simulator"
    );
    for robot in [
        "conav-robot",
        "conav-bus",
        "conav-protocol",
        "conav-drivers",
    ] {
        assert!(graph.contains_key(robot), "{robot} is locked");
        let deps = reachable(&graph, &robot.to_owned());
        assert!(
            !deps.contains("conav-sim"),
            "{robot} reaches conav-sim: {deps:?}"
        );
    }
}

/// A path in a crate, from its root, segment by segment.
type ModulePath = Vec<String>;

/// One crate's source files by module path (`[]` for lib.rs, `["stages", "plan"]` for
/// stages/plan.rs), each with its code: comments and the unit-test module cut off.
fn crate_files(src: &std::path::Path) -> BTreeMap<Vec<String>, String> {
    fn walk(dir: &std::path::Path, path: Vec<String>, out: &mut BTreeMap<Vec<String>, String>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .expect("source directory")
            .map(|e| e.expect("directory entry").path())
            .collect();
        entries.sort();
        for p in entries {
            let name = p
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("")
                .to_owned();
            if p.is_dir() {
                let mut sub = path.clone();
                sub.push(name);
                walk(&p, sub, out);
            } else if p.extension().is_some_and(|e| e == "rs") && name != "tests" {
                let mut module = path.clone();
                if name != "mod" && name != "lib" {
                    module.push(name);
                }
                let text = std::fs::read_to_string(&p).expect("source file");
                out.insert(module, code_of(&text));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(src, Vec::new(), &mut out);
    out
}

/// `text` without its comments and without a trailing `#[cfg(test)] mod tests`.
fn code_of(text: &str) -> String {
    let mut out = String::new();
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        if line.trim() == "#[cfg(test)]"
            && lines
                .peek()
                .is_some_and(|n| n.trim().starts_with("mod tests"))
        {
            break;
        }
        let code = match line.find("//") {
            Some(i) if !line[..i].contains('"') => &line[..i],
            _ if line.trim_start().starts_with("//") => "",
            _ => line,
        };
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// Expands one `use` tree (`a::{b, c::{D, E}}`) into its paths.
fn expand_use(tree: &str, prefix: &[String], out: &mut Vec<Vec<String>>) {
    let tree = tree.trim();
    if let Some(open) = tree.find('{') {
        let head: Vec<String> = tree[..open]
            .split("::")
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_owned)
            .collect();
        let mut base = prefix.to_vec();
        base.extend(head);
        let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
        let (mut depth, mut start) = (0, 0);
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    expand_use(&inner[start..i], &base, out);
                    start = i + 1;
                }
                _ => {}
            }
        }
        expand_use(&inner[start..], &base, out);
        return;
    }
    let first = tree.split(" as ").next().unwrap_or("").trim();
    if first.is_empty() {
        return;
    }
    let mut path = prefix.to_vec();
    path.extend(first.split("::").map(|s| s.trim().to_owned()));
    out.push(path);
}

/// The paths a file names, made absolute (from the crate root): its `use` items and its
/// inline `crate::`, `super::` and child-module paths. A `pub use` in a module file is a
/// re-export, returned apart: the name it gives and the path it stands for.
fn named_paths(
    module: &[String],
    is_dir_module: bool,
    code: &str,
    children: &BTreeSet<String>,
) -> (Vec<ModulePath>, Vec<(String, ModulePath)>) {
    // The module `super::` means, seen from this file.
    let parent: Vec<String> = module[..module.len().saturating_sub(1)].to_vec();
    let absolute = |mut p: Vec<String>| -> Option<Vec<String>> {
        let mut at: Vec<String> = match p.first().map(String::as_str) {
            Some("crate") => {
                p.remove(0);
                Vec::new()
            }
            Some("self") => {
                p.remove(0);
                module.to_vec()
            }
            Some("super") => {
                p.remove(0);
                let mut base = parent.clone();
                while p.first().is_some_and(|s| s == "super") {
                    p.remove(0);
                    base.pop();
                }
                return Some(base.into_iter().chain(p).collect());
            }
            Some(first) if children.contains(first) => module.to_vec(),
            _ => return None,
        };
        at.extend(p);
        Some(at)
    };
    let (mut paths, mut exports) = (Vec::new(), Vec::new());
    let mut rest = code;
    // `use` items, and the code without them.
    let mut others = String::new();
    while let Some(i) = rest.find("use ") {
        let line_start = rest[..i].rfind('\n').map_or(0, |n| n + 1);
        let lead = rest[line_start..i].trim();
        let after = &rest[i + 4..];
        let end = after.find(';').unwrap_or(after.len());
        if lead.is_empty() || lead.starts_with("pub") {
            let public = !lead.is_empty();
            let mut trees = Vec::new();
            expand_use(&after[..end], &[], &mut trees);
            for t in trees.into_iter().filter_map(absolute) {
                if public && is_dir_module {
                    let name = t.last().cloned().unwrap_or_default();
                    exports.push((name, t));
                } else {
                    paths.push(t);
                }
            }
            others.push_str(&rest[..i]);
        } else {
            others.push_str(&rest[..i + 4 + end]);
        }
        rest = &after[end..];
    }
    others.push_str(rest);
    let code = others.as_str();
    // Inline paths: `crate::a::b`, `super::x`, `child::y`.
    let bytes = code.as_bytes();
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut i = 0;
    while i < bytes.len() {
        if ident(bytes[i]) && (i == 0 || !(ident(bytes[i - 1]) || bytes[i - 1] == b':')) {
            let mut j = i;
            while j < bytes.len() && (ident(bytes[j]) || bytes[j] == b':') {
                j += 1;
            }
            let chain = &code[i..j];
            let segments: Vec<String> = chain
                .split("::")
                .filter(|s| !s.is_empty())
                .map(str::to_owned)
                .collect();
            if chain.contains("::") {
                if let Some(p) = absolute(segments) {
                    paths.push(p);
                }
            }
            i = j;
        } else {
            i += 1;
        }
    }
    (paths, exports)
}

/// Each file's imports among the crate's own files, by module path.
fn import_graph(src: &std::path::Path) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let files = crate_files(src);
    let is_dir = |m: &Vec<String>| {
        m.is_empty() || {
            let dir = m.iter().fold(src.to_path_buf(), |p, s| p.join(s));
            dir.join("mod.rs").exists()
        }
    };
    let children_of = |m: &Vec<String>| -> BTreeSet<String> {
        files
            .keys()
            .filter(|k| k.len() == m.len() + 1 && k.starts_with(m))
            .map(|k| k[m.len()].clone())
            .collect()
    };
    let mut named = BTreeMap::new();
    let mut exports: BTreeMap<Vec<String>, BTreeMap<String, Vec<String>>> = BTreeMap::new();
    for (module, code) in &files {
        let (paths, ex) = named_paths(module, is_dir(module), code, &children_of(module));
        named.insert(module.clone(), paths);
        exports.insert(module.clone(), ex.into_iter().collect());
    }
    // The file a path lands in: its longest prefix that is a file, through re-exports.
    let resolve = |path: &[String]| -> Option<Vec<String>> {
        let mut path = path.to_vec();
        for _ in 0..8 {
            let k = (0..=path.len())
                .rev()
                .find(|&k| files.contains_key(&path[..k]))?;
            let module = path[..k].to_vec();
            match path.get(k).and_then(|name| exports.get(&module)?.get(name)) {
                Some(target) => {
                    let mut next = target.clone();
                    next.extend(path[k + 1..].iter().cloned());
                    path = next;
                }
                None => return Some(module),
            }
        }
        None
    };
    named
        .iter()
        .map(|(module, paths)| {
            let targets = paths
                .iter()
                .filter_map(|p| resolve(p))
                .filter(|t| t != module)
                .collect();
            (module.clone(), targets)
        })
        .collect()
}

/// The import circles in a graph: each strongly connected set of more than one file.
fn circles(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<Vec<String>> {
    let name = |m: &Vec<String>| {
        if m.is_empty() {
            "lib".to_owned()
        } else {
            m.join("/")
        }
    };
    let reached: BTreeMap<_, _> = (graph.keys())
        .map(|m| (m.clone(), reachable(graph, m)))
        .collect();
    let mut done = BTreeSet::new();
    let mut out = Vec::new();
    for m in graph.keys() {
        if done.contains(m) || !reached[m].contains(m) {
            continue;
        }
        let set: Vec<Vec<String>> = graph
            .keys()
            .filter(|o| reached[m].contains(*o) && reached[*o].contains(m))
            .cloned()
            .collect();
        done.extend(set.iter().cloned());
        out.push(set.iter().map(name).collect());
    }
    out
}

#[test]
fn no_file_imports_a_file_that_imports_it() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for krate in [
        "protocol", "robot", "bus", "mapstore", "sim", "ui", "drivers", ".",
    ] {
        let graph = import_graph(&root.join(krate).join("src"));
        let edges: usize = graph.values().map(BTreeSet::len).sum();
        assert!(
            !graph.is_empty() && (graph.len() < 10 || 2 * edges > graph.len()),
            "{krate}: its files and imports were read ({} files, {edges} imports)",
            graph.len()
        );
        let found = circles(&graph);
        assert!(found.is_empty(), "{krate}: import circles: {found:?}");
    }
}

#[test]
fn the_circle_check_finds_a_circle_through_a_re_export() {
    let dir = std::env::temp_dir().join(format!("conav-circles-{}", std::process::id()));
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("stages")).unwrap();
    let write = |p: &str, s: &str| std::fs::write(src.join(p), s).unwrap();
    write("lib.rs", "pub mod a;\npub mod stages;\npub use a::Thing;\n");
    write(
        "a.rs",
        "use crate::stages::{plan::Plan, Other};\npub struct Thing;\n",
    );
    write("stages/mod.rs", "pub mod plan;\npub use plan::Other;\n");
    write(
        "stages/plan.rs",
        "// use crate::a; (a comment)\npub struct Plan(crate::Thing);\npub struct Other;\n",
    );
    let graph = import_graph(&src);
    let found = circles(&graph);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(found, vec![vec!["a".to_owned(), "stages/plan".to_owned()]]);
}
