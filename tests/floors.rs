//! The repository's floors, checked: `shared/` (what the services share), `services/` (one crate
//! per process of the cell), `tools/` (the operator's applications). A crate depends only on its
//! own floor or the floors below (services not even on each other), `servo-rt` on nothing of
//! ours, and inside a crate no module reaches, through `crate::` or `super::` paths, a module that
//! reaches back to it (no circle); no source file outside the tests over 700 lines, no command
//! file of `servo` over 400. docs/ARCHITECTURE.md ("Crates") describes the same floors.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

fn top() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// A workspace crate: its name, its folder relative to the top, and the names of the workspace
/// crates it depends on (normal and build dependencies; dev-dependencies apart).
struct Crate {
    name: String,
    dir: PathBuf,
    deps: Vec<String>,
    dev_deps: Vec<String>,
}

fn workspace() -> Vec<Crate> {
    let top = top();
    let out = Command::new(env!("CARGO"))
        .current_dir(&top)
        .args([
            "metadata",
            "--no-deps",
            "--format-version",
            "1",
            "--offline",
        ])
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata is JSON");
    let packages = meta["packages"].as_array().expect("packages");
    let ours: BTreeSet<String> = packages
        .iter()
        .map(|p| p["name"].as_str().expect("name").to_string())
        .collect();
    packages
        .iter()
        .map(|p| {
            let manifest = PathBuf::from(p["manifest_path"].as_str().expect("manifest_path"));
            let dir = manifest
                .parent()
                .expect("manifest's folder")
                .strip_prefix(&top)
                .expect("a member under the top")
                .to_path_buf();
            let mut deps = Vec::new();
            let mut dev_deps = Vec::new();
            for d in p["dependencies"].as_array().expect("dependencies") {
                let name = d["name"].as_str().expect("dependency name").to_string();
                if !ours.contains(&name) {
                    continue;
                }
                if d["kind"].as_str() == Some("dev") {
                    dev_deps.push(name);
                } else {
                    deps.push(name);
                }
            }
            Crate {
                name: p["name"].as_str().expect("name").to_string(),
                dir,
                deps,
                dev_deps,
            }
        })
        .collect()
}

/// 0 for `shared/`, 1 for `services/`, 2 for `tools/`; `None` for `tests/` and `benches/`, which
/// may use every floor.
fn floor(dir: &Path) -> Option<u8> {
    match dir.components().next()?.as_os_str().to_str()? {
        "shared" => Some(0),
        "services" => Some(1),
        "tools" => Some(2),
        _ => None,
    }
}

#[test]
fn every_crate_depends_only_on_its_floor_or_below() {
    let crates = workspace();
    assert!(crates.len() >= 20, "found only {} crates", crates.len());
    let floors: BTreeMap<&str, (Option<u8>, &Path)> = crates
        .iter()
        .map(|c| (c.name.as_str(), (floor(&c.dir), c.dir.as_path())))
        .collect();
    let mut wrong = Vec::new();
    for c in &crates {
        let Some(own) = floor(&c.dir) else { continue };
        for d in c.deps.iter().chain(&c.dev_deps) {
            let (theirs, their_dir) = floors[d.as_str()];
            let ok = match theirs {
                None => false,
                // A process does not link another process's crate.
                Some(1) if own == 1 => false,
                Some(t) => t <= own,
            };
            if !ok {
                wrong.push(format!(
                    "{} ({}) depends on {d} ({})",
                    c.name,
                    c.dir.display(),
                    their_dir.display()
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "arrows back up:\n{}", wrong.join("\n"));
}

#[test]
fn servo_rt_depends_on_nothing_of_ours() {
    let crates = workspace();
    let rt = crates
        .iter()
        .find(|c| c.name == "servo-rt")
        .expect("servo-rt is a member");
    assert!(rt.deps.is_empty(), "servo-rt depends on {:?}", rt.deps);
}

/// A file's module path inside its crate: `src/lib.rs` is `[]`, `src/a/b.rs` and `src/a/b/mod.rs`
/// are `[a, b]`.
fn module_path(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("lib" | "main" | "mod")
    ) {
        parts.pop();
    }
    parts
}

fn is_ident_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The paths of the use tree (or plain path) at the start of `s`, each prefixed with `base`:
/// `a::b::c` gives `[a, b, c]`, `a::{b::c, d}` gives `[a, b, c]` and `[a, d]`.
fn use_tree(base: &[String], s: &str, out: &mut Vec<Vec<String>>) {
    let mut path = base.to_vec();
    let mut rest = s.trim_start();
    loop {
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 1;
            let mut start = 0;
            for (i, ch) in group.char_indices() {
                match ch {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 || (ch == ',' && depth == 1) {
                    use_tree(&path, &group[start..i], out);
                    start = i + 1;
                    if depth == 0 {
                        break;
                    }
                }
            }
            return;
        }
        let n = rest.find(|c: char| !is_ident_char(c)).unwrap_or(rest.len());
        if n == 0 {
            break;
        }
        if &rest[..n] != "self" {
            path.push(rest[..n].to_string());
        }
        rest = &rest[n..];
        match rest.strip_prefix("::") {
            Some(r) => rest = r,
            None => break,
        }
    }
    out.push(path);
}

/// The module paths a file's code names through `crate::` and `super::` (groups
/// `crate::{a, b::c}` give each item), resolved against the file's own module path `here`.
fn named_paths(code: &str, here: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut from = 0;
    loop {
        let next = ["crate::", "super::"]
            .into_iter()
            .filter_map(|k| code[from..].find(k).map(|i| (from + i, k)))
            .min_by_key(|(i, _)| *i);
        let Some((at, kind)) = next else { break };
        from = at + kind.len();
        if at > 0 && code[..at].ends_with(|c: char| is_ident_char(c) || c == ':') {
            continue;
        }
        let mut base: Vec<String> = if kind == "crate::" {
            Vec::new()
        } else {
            here[..here.len().saturating_sub(1)].to_vec()
        };
        let mut rest = &code[from..];
        while let Some(r) = rest.strip_prefix("super::") {
            base.pop();
            rest = r;
            from += "super::".len();
        }
        use_tree(&base, rest, &mut out);
    }
    out
}

/// The code of a file before its unit tests, without line comments.
fn code_of(text: &str) -> String {
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// Edges between sibling modules of one crate: `a -> b` when code in `a` (or below it) names
/// `b` (or something below it), `a` and `b` children of the same module.
fn module_edges(src: &Path) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let modules: BTreeSet<Vec<String>> = files
        .iter()
        .map(|f| module_path(f.strip_prefix(src).expect("under src")))
        .collect();
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for f in &files {
        let here = module_path(f.strip_prefix(src).expect("under src"));
        let code = code_of(&std::fs::read_to_string(f).expect("a readable source file"));
        for mut there in named_paths(&code, &here) {
            while !there.is_empty() && !modules.contains(&there) {
                there.pop();
            }
            let k = here.iter().zip(&there).take_while(|(a, b)| a == b).count();
            if k == here.len() || k == there.len() {
                continue; // a module and its own ancestor or descendant
            }
            edges
                .entry(here[..=k].to_vec())
                .or_default()
                .insert(there[..=k].to_vec());
        }
    }
    edges
}

/// One module that reaches itself again through the edges, with the way round, if any.
fn a_circle(edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Option<Vec<Vec<String>>> {
    for start in edges.keys() {
        let mut stack = vec![(start.clone(), vec![start.clone()])];
        let mut seen = BTreeSet::new();
        while let Some((m, way)) = stack.pop() {
            for next in edges.get(&m).into_iter().flatten() {
                if next == start {
                    let mut way = way.clone();
                    way.push(next.clone());
                    return Some(way);
                }
                if seen.insert(next.clone()) {
                    let mut way = way.clone();
                    way.push(next.clone());
                    stack.push((next.clone(), way));
                }
            }
        }
    }
    None
}

#[test]
fn the_circle_finder_sees_two_modules_naming_each_other() {
    let dir = tempfile::tempdir().expect("tempdir");
    let src = dir.path().join("src");
    std::fs::create_dir_all(src.join("cmd")).expect("mkdir");
    std::fs::write(src.join("main.rs"), "mod cmd;\n").expect("write");
    std::fs::write(src.join("cmd/mod.rs"), "pub mod ops;\npub mod remote;\n").expect("write");
    std::fs::write(
        src.join("cmd/ops.rs"),
        "pub fn status() { super::remote::status() }\n",
    )
    .expect("write");
    std::fs::write(
        src.join("cmd/remote.rs"),
        "use crate::cmd::{ops::print, other};\npub fn status() {}\n",
    )
    .expect("write");
    let circle = a_circle(&module_edges(&src)).expect("ops and remote name each other");
    assert_eq!(circle.len(), 3, "{circle:?}");
    // Without the way back, no circle; a test module's `super::` does not count.
    std::fs::write(
        src.join("cmd/remote.rs"),
        "pub fn status() {}\n#[cfg(test)]\nmod tests { use super::super::ops; }\n",
    )
    .expect("write");
    assert_eq!(a_circle(&module_edges(&src)), None);
}

#[test]
fn no_two_modules_of_a_crate_reach_each_other() {
    let top = top();
    let mut circles = Vec::new();
    for c in workspace() {
        let src = top.join(&c.dir).join("src");
        if !src.is_dir() {
            continue;
        }
        if let Some(way) = a_circle(&module_edges(&src)) {
            let way: Vec<String> = way.iter().map(|m| m.join("::")).collect();
            circles.push(format!("{}: {}", c.name, way.join(" -> ")));
        }
    }
    assert!(
        circles.is_empty(),
        "modules in a circle:\n{}",
        circles.join("\n")
    );
}

/// The tracked source files, as paths relative to the top (every file under the top when the
/// copy has no git metadata).
fn sources() -> Vec<PathBuf> {
    let top = top();
    let listed = Command::new("git")
        .arg("-C")
        .arg(&top)
        .args(["ls-files", "-z", "*.rs"])
        .output()
        .ok()
        .filter(|o| o.status.success() && !o.stdout.is_empty());
    match listed {
        Some(o) => o
            .stdout
            .split(|b| *b == 0)
            .filter(|p| !p.is_empty())
            .map(|p| PathBuf::from(String::from_utf8_lossy(p).as_ref()))
            .filter(|p| top.join(p).is_file())
            .collect(),
        None => {
            let mut all = Vec::new();
            for floor in ["shared", "services", "tools"] {
                rust_files(&top.join(floor), &mut all);
            }
            all.into_iter()
                .filter_map(|p| p.strip_prefix(&top).ok().map(Path::to_path_buf))
                .collect()
        }
    }
}

/// Test code: `tests/` folders, `tests.rs` and `*_tests.rs` modules, benches, fuzz targets.
fn is_test_code(p: &Path) -> bool {
    let s = p.to_string_lossy();
    s.starts_with("tests/")
        || s.starts_with("benches/")
        || s.starts_with("fuzz/")
        || s.contains("/tests/")
        || s.contains("/benches/")
        || s.ends_with("/tests.rs")
        || s.ends_with("_tests.rs")
}

fn lines_of(p: &Path) -> usize {
    std::fs::read_to_string(top().join(p))
        .expect("a readable source file")
        .lines()
        .count()
}

#[test]
fn no_source_file_is_over_700_lines() {
    let files = sources();
    assert!(files.len() > 100, "found only {} sources", files.len());
    let long: Vec<String> = files
        .iter()
        .filter(|p| !is_test_code(p))
        .map(|p| (p, lines_of(p)))
        .filter(|(_, n)| *n > 700)
        .map(|(p, n)| format!("{} ({n} lines)", p.display()))
        .collect();
    assert!(long.is_empty(), "over 700 lines:\n{}", long.join("\n"));
}

#[test]
fn no_command_file_is_over_400_lines() {
    let long: Vec<String> = sources()
        .iter()
        .filter(|p| p.starts_with("tools/servo/src/cmd") && !is_test_code(p))
        .map(|p| (p, lines_of(p)))
        .filter(|(_, n)| *n > 400)
        .map(|(p, n)| format!("{} ({n} lines)", p.display()))
        .collect();
    assert!(long.is_empty(), "over 400 lines:\n{}", long.join("\n"));
}
