//! The layers ARCHITECTURE.md states, checked against the `Cargo.toml`s
//! and the imports: crates point one way, the node crates know nothing of
//! the runtime that steps them, the modules of `stack` and `railsteer`
//! form no import cycle, and the default members' build compiles its
//! dependencies with the features the workspace's test build gives them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The workspace root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is in the workspace")
        .to_path_buf()
}

/// The workspace's members, as `Cargo.toml` lists them.
fn members() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    doc["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap().to_string())
        .collect()
}

/// The workspace crates `member` depends on (not its dev-dependencies).
fn workspace_deps(member: &str, all: &[String]) -> BTreeSet<String> {
    let text = std::fs::read_to_string(root().join(member).join("Cargo.toml")).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    doc.get("dependencies")
        .and_then(|d| d.as_table())
        .map(|d| d.keys().filter(|k| all.contains(k)).cloned().collect())
        .unwrap_or_default()
}

const NODE_CRATES: [&str; 5] = ["plant", "sensors", "controller", "actuators", "supervisor"];

#[test]
fn crates_point_one_way() {
    let all = members();
    let deps: BTreeMap<String, BTreeSet<String>> = all
        .iter()
        .map(|m| (m.clone(), workspace_deps(m, &all)))
        .collect();
    let allowed = |m: &str| -> Vec<&str> {
        match m {
            "workspace-hack" => vec![],
            "rt-core" => vec!["workspace-hack"],
            "linkage" | "iolink" | "tape" => vec!["rt-core"],
            m if NODE_CRATES.contains(&m) => vec!["rt-core", "linkage", "iolink"],
            "stack" => {
                let mut v = vec!["rt-core", "linkage", "iolink", "tape"];
                v.extend(NODE_CRATES);
                v
            }
            "railsteer" => {
                let mut v = vec!["rt-core", "linkage", "iolink", "tape", "stack"];
                v.extend(NODE_CRATES);
                v
            }
            "remote" => {
                let mut v = vec!["rt-core", "linkage", "iolink", "tape", "stack", "railsteer"];
                v.extend(NODE_CRATES);
                v
            }
            "tests" => all.iter().map(String::as_str).collect(),
            other => panic!("{other}: a crate ARCHITECTURE.md does not place"),
        }
    };
    for (m, d) in &deps {
        let ok = allowed(m);
        for dep in d {
            assert!(
                ok.contains(&dep.as_str()),
                "{m} depends on {dep}: against the layers of ARCHITECTURE.md"
            );
        }
    }
    // The layers are not vacuous: the stack is built on the node crates.
    for n in NODE_CRATES {
        assert!(deps["stack"].contains(n), "stack without {n}");
    }
    assert!(deps["railsteer"].contains("stack"));
    assert!(deps["remote"].contains("railsteer"));
}

/// The non-test source files of a crate, with their text up to the first
/// `#[cfg(test)]` and without line comments.
fn sources(dir: &Path) -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let text = std::fs::read_to_string(&p).unwrap();
                let code = text.split("#[cfg(test)]").next().unwrap_or_default();
                let code: String = code
                    .lines()
                    .map(|l| l.split("//").next().unwrap_or_default())
                    .collect::<Vec<_>>()
                    .join("\n");
                out.push((p, code));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn node_crates_know_neither_the_real_clock_nor_iceoryx2() {
    for n in NODE_CRATES {
        let files = sources(&root().join(n).join("src"));
        assert!(!files.is_empty(), "{n} has sources");
        for (p, code) in files {
            for banned in ["rt_core::exec", "rt_core::ipc", "iceoryx2", "nix::"] {
                assert!(
                    !code.contains(banned),
                    "{} uses {banned}: a node gets its time and ports from the runtime",
                    p.display()
                );
            }
        }
    }
}

/// The top-level module a source file of `src` belongs to (`None` for the
/// crate root).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (!matches!(name.as_str(), "lib" | "main")).then_some(name)
}

/// The top-level modules `code` names through `crate::`, alone or in a
/// `use crate::{…}` group.
fn crate_refs(code: &str) -> BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let before = code[..i].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // Top-level names of the group, up to its matching brace.
            let mut depth = 0;
            let mut at_name = true;
            for (j, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => at_name = true,
                    c if at_name && depth == 0 && (c.is_alphanumeric() || c == '_') => {
                        out.insert(ident(&group[j..]));
                        at_name = false;
                    }
                    _ => {}
                }
            }
        } else {
            let name = ident(rest);
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

/// The import graph between the top-level modules of `src`.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let files = sources(src);
    let modules: BTreeSet<String> = files
        .iter()
        .filter_map(|(p, _)| module_of(src, p))
        .collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (p, code) in &files {
        let Some(m) = module_of(src, p) else {
            continue;
        };
        let refs: Vec<String> = crate_refs(code)
            .into_iter()
            .filter(|r| r != &m && modules.contains(r))
            .collect();
        g.entry(m).or_default().extend(refs);
    }
    g
}

/// A cycle of `g`, if it has one.
fn find_cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        g: &BTreeMap<String, BTreeSet<String>>,
        m: &str,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == m) {
            let mut c = path[at..].to_vec();
            c.push(m.to_string());
            return Some(c);
        }
        if done.contains(m) {
            return None;
        }
        path.push(m.to_string());
        for n in g.get(m).into_iter().flatten() {
            if let Some(c) = visit(g, n, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(m.to_string());
        None
    }
    let mut done = BTreeSet::new();
    g.keys()
        .find_map(|m| visit(g, m, &mut Vec::new(), &mut done))
}

#[test]
fn the_cycle_finder_finds_a_cycle_and_the_scanner_reads_groups() {
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec![]),
    ]
    .into_iter()
    .map(|(k, v)| (k.into(), v.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(
        find_cycle(&g),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
    let refs = crate_refs("use crate::{config::Config, graph::{self, X}};\nfn f() { crate::simrun::run(); supercrate::x }");
    let want: BTreeSet<String> = ["config", "graph", "simrun"].map(String::from).into();
    assert_eq!(refs, want);
}

#[test]
fn the_modules_of_stack_and_railsteer_form_no_import_cycle() {
    for krate in ["stack", "railsteer"] {
        let g = module_graph(&root().join(krate).join("src"));
        assert!(g.len() > 5, "{krate}: {g:?}");
        if let Some(c) = find_cycle(&g) {
            panic!("{krate}: an import cycle: {}", c.join(" -> "));
        }
    }
}

#[test]
fn only_the_subcommands_read_the_apps_config() {
    // The app's config assembles the jobs' sections; a job takes the
    // stack's config and its own section, so it never imports it.
    let src = root().join("railsteer").join("src");
    let g = module_graph(&src);
    for (m, refs) in &g {
        assert!(
            m == "cmd" || !refs.contains("config"),
            "railsteer::{m} imports the app's config; hand it the stack's and its section"
        );
    }
    for job in ["bench", "campaign", "envelope"] {
        assert!(
            g["config"].contains(job),
            "the app's config assembles [{job}]"
        );
    }
}

/// Every package `cargo tree` lists, with the features it is compiled with
/// (the union over its lines), for `args` (the workspace root's build).
/// The key is `name version` and `host` or `target`: what build scripts
/// and procedural macros use is compiled for the host, with features of
/// its own.
fn features_of(args: &[&str]) -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["tree", "--offline", "-f", "{p} [{f}]"])
        .args(args)
        .current_dir(root())
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo tree {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut m: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    // The open ancestors of the line: (depth, whether on the host).
    let mut open: Vec<(usize, bool)> = Vec::new();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        // The tree's indent is four columns per level, in box-drawing
        // characters and spaces.
        let body = line.trim_start_matches(['│', '├', '└', '─', ' ', '\u{a0}']);
        let depth = (line.chars().count() - body.chars().count()) / 4;
        while open.last().is_some_and(|&(d, _)| d >= depth) {
            open.pop();
        }
        let parent_host = open.last().is_some_and(|&(_, h)| h);
        if body.starts_with("[build-dependencies]") {
            open.push((depth, true));
            continue;
        }
        if body.starts_with("[dev-dependencies]") {
            open.push((depth, parent_host));
            continue;
        }
        // `name vX.Y.Z (path)? (proc-macro)? [f1,f2] (*)?`
        let body = body.trim_end_matches(" (*)");
        let Some((head, feats)) = body.rsplit_once(" [") else {
            continue;
        };
        let mut words = head.split_whitespace();
        let (Some(name), Some(version)) = (words.next(), words.next()) else {
            continue;
        };
        let host = parent_host || head.contains("(proc-macro)");
        open.push((depth, host));
        let side = if host { "host" } else { "target" };
        m.entry(format!("{name} {version} ({side})"))
            .or_default()
            .extend(
                feats
                    .trim_end_matches(']')
                    .split(',')
                    .filter(|f| !f.is_empty())
                    .map(str::to_string),
            );
    }
    m
}

/// `cargo run --release` (the default members) and `scripts/test` (the
/// whole workspace with its dev-dependencies) compile each dependency they
/// share with the same features: otherwise the test build after a first
/// run recompiles that dependency and everything above it. The remedy for
/// a difference is a line in `workspace-hack/Cargo.toml`.
#[test]
fn the_release_build_and_the_test_build_compile_shared_dependencies_alike() {
    let build = features_of(&["-e", "normal,build"]);
    let test = features_of(&["--workspace", "-e", "normal,build,dev"]);
    assert!(build.len() > 100, "{} packages", build.len());
    let differ: Vec<String> = build
        .iter()
        .filter_map(|(p, f)| {
            let more: Vec<&String> = test.get(p)?.difference(f).collect();
            (!more.is_empty()).then(|| format!("{p}: {more:?}"))
        })
        .collect();
    assert!(
        differ.is_empty(),
        "the test build adds features to what `cargo build` compiles; add them to \
         workspace-hack/Cargo.toml ([build-dependencies] for the host's):\n{}",
        differ.join("\n")
    );
}
