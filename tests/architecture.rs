//! The layering, checked: no import cycle between the library's modules.
//! Each file of `src/` is a module (`a/b.rs` is `a::b`, `a/mod.rs` is
//! `a`); a path `crate::a::b::Item` or `super::b` outside tests and
//! comments is an arrow to the deepest module it names. Arrows between a
//! module and its own ancestors are structure, not layering, and are not
//! counted; any other cycle fails with its members named.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// `a::b` for `src/a/b.rs` and `src/a/b/mod.rs`; "" for `src/lib.rs`.
fn module_of(rel: &Path) -> String {
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts.join("::")
}

fn files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The code of a file without comments, strings' contents kept, tests cut.
fn code(text: &str) -> String {
    let mut out = String::new();
    for line in text.lines() {
        if line.trim_start().starts_with("#[cfg(test)]") {
            break;
        }
        let line = match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        };
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// Expands `a::{b, c::{d, e}}` into `a::b`, `a::c::d`, `a::c::e`.
fn expand(path: &str) -> Vec<String> {
    let Some(open) = path.find('{') else { return vec![path.to_string()] };
    let (head, rest) = (&path[..open], &path[open + 1..]);
    // The matching brace.
    let mut depth = 1;
    let mut close = rest.len();
    for (i, ch) in rest.char_indices() {
        match ch {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    close = i;
                    break;
                }
            }
            _ => {}
        }
    }
    let inner = &rest[..close];
    let mut items = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, ch) in inner.char_indices() {
        match ch {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                items.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    items.push(&inner[start..]);
    items.iter().filter(|s| !s.trim().is_empty()).flat_map(|s| expand(&format!("{head}{}", s.trim()))).collect()
}

/// Every `crate::...` and `super::...` path in `code`, braces expanded, as module segments from the root.
fn paths(code: &str, here: &str) -> Vec<Vec<String>> {
    let mut found = Vec::new();
    let bytes = code.as_bytes();
    for start in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(i) = code[from..].find(start) {
            let at = from + i;
            from = at + start.len();
            if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_' || bytes[at - 1] == b':') {
                continue;
            }
            // The path runs over identifiers, `::`, braces, commas and spaces inside braces.
            let mut depth = 0;
            let mut end = at;
            for (k, ch) in code[at..].char_indices() {
                let ok = ch.is_alphanumeric()
                    || ch == '_'
                    || ch == ':'
                    || ch == '{'
                    || (ch == '}' && depth > 0)
                    || (depth > 0 && (ch == ',' || ch.is_whitespace()));
                if !ok {
                    break;
                }
                match ch {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                end = at + k + ch.len_utf8();
            }
            for p in expand(&code[at..end]) {
                let mut segs: Vec<String> = p.split("::").map(str::trim).map(String::from).collect();
                let mut base: Vec<String> =
                    if here.is_empty() { vec![] } else { here.split("::").map(String::from).collect() };
                if segs[0] == "crate" {
                    base.clear();
                    segs.remove(0);
                } else {
                    while segs.first().is_some_and(|s| s == "super") {
                        segs.remove(0);
                        base.pop();
                    }
                }
                base.extend(segs.into_iter().filter(|s| !s.is_empty() && s != "self"));
                found.push(base);
            }
        }
    }
    found
}

fn is_ancestor(a: &str, b: &str) -> bool {
    a.is_empty() || b.starts_with(&format!("{a}::"))
}

/// The sources of both crates, by module: the core's modules are
/// re-exported at the top crate's root, so `crate::grid` names one module
/// on either side and the two trees form one namespace.
fn workspace_modules() -> BTreeMap<String, String> {
    let mut modules: BTreeMap<String, String> = BTreeMap::new();
    for src in [crate::util::root().join("crates/core/src"), crate::util::root().join("src")] {
        let mut all = Vec::new();
        files(&src, &mut all);
        all.retain(|p| !p.ends_with("main.rs"));
        for p in &all {
            let rel = p.strip_prefix(&src).unwrap();
            modules.entry(module_of(rel)).or_default().push_str(&std::fs::read_to_string(p).unwrap());
        }
    }
    modules
}

/// The planner core is a crate of its own that the compiler keeps below
/// the MAVLink side: its manifest names no tokio, no mavlink and not the
/// `riskplan` crate, so no core module can import upwards (clap only as an
/// optional feature).
#[test]
fn the_planner_core_depends_on_no_async_runtime_link_or_upper_crate() {
    let manifest = std::fs::read_to_string(crate::util::root().join("crates/core/Cargo.toml")).unwrap();
    let deps: Vec<&str> = manifest
        .split("\n[")
        .filter(|section| section.starts_with("dependencies]") || section.starts_with("dev-dependencies]"))
        .flat_map(|section| section.lines().skip(1))
        .filter_map(|l| l.split('=').next().map(str::trim))
        .filter(|name| !name.is_empty() && !name.starts_with('#'))
        .collect();
    assert!(deps.contains(&"ort") && deps.contains(&"serde"), "the manifest was not read: {deps:?}");
    for banned in ["tokio", "tokio-serial", "mavlink", "riskplan"] {
        assert!(!deps.contains(&banned), "riskplan-core depends on {banned}: {deps:?}");
    }
    // clap only behind the optional feature that derives `ValueEnum` on the core's choices.
    let clap = manifest.lines().find(|l| l.starts_with("clap = {")).unwrap_or_default();
    assert!(clap.is_empty() || clap.contains("optional = true"), "clap is optional in the core: {clap}");
    let top = std::fs::read_to_string(crate::util::root().join("Cargo.toml")).unwrap();
    assert!(top.contains("riskplan-core = { path = \"crates/core\""), "the top crate builds on the core");
}

#[test]
fn the_library_has_no_import_cycle_between_modules() {
    let modules = workspace_modules();
    assert!(modules.contains_key("search::asd") && modules.contains_key("daemon::worker"), "both crates are read");
    // `super` in `a/b.rs` (module a::b) is `a`; in `a/mod.rs` (module a) it is the root.
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (m, text) in &modules {
        for segs in paths(&code(text), m) {
            // The deepest module the path names.
            let mut target = String::new();
            for k in (1..=segs.len()).rev() {
                let cand = segs[..k].join("::");
                if modules.contains_key(&cand) {
                    target = cand;
                    break;
                }
            }
            if target.is_empty() || &target == m || is_ancestor(&target, m) || is_ancestor(m, &target) {
                continue;
            }
            edges.entry(m.clone()).or_default().insert(target);
        }
    }
    let described = cycles(&edges, modules.keys());
    assert!(described.is_empty(), "import cycles between modules:\n  {}", described.join("\n  "));
    // And between the top-level modules, children included: the layers.
    let top = |m: &str| m.split("::").next().unwrap_or_default().to_string();
    let mut layers: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (a, bs) in &edges {
        for b in bs {
            if top(a) != top(b) && !top(a).is_empty() && !top(b).is_empty() {
                layers.entry(top(a)).or_default().insert(top(b));
            }
        }
    }
    let names: BTreeSet<String> = modules.keys().map(|m| top(m)).filter(|m| !m.is_empty()).collect();
    let described = cycles(&layers, names.iter());
    assert!(described.is_empty(), "import cycles between top-level modules:\n  {}", described.join("\n  "));
    // The checker sees arrows at all (a parser that found none would pass everything).
    assert!(edges.get("daemon::worker").is_some_and(|e| e.contains("delivery")), "{:?}", edges.get("daemon::worker"));
}

/// The arrows of `edges` that lie on a cycle (`a -> b` where `a` is reachable from `b`).
fn cycles<'a>(edges: &BTreeMap<String, BTreeSet<String>>, nodes: impl Iterator<Item = &'a String>) -> Vec<String> {
    let reaches = |from: &str, to: &str| {
        let (mut seen, mut stack) = (BTreeSet::new(), vec![from.to_string()]);
        while let Some(v) = stack.pop() {
            if v == to {
                return true;
            }
            if seen.insert(v.clone()) {
                stack.extend(edges.get(&v).into_iter().flatten().cloned());
            }
        }
        false
    };
    nodes
        .flat_map(|a| edges.get(a).into_iter().flatten().map(move |b| (a, b)))
        .filter(|(a, b)| reaches(b, a))
        .map(|(a, b)| format!("{a} -> {b}"))
        .collect()
}
