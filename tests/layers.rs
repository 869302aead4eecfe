//! The module layering of `src/`: every file belongs to the layer of its
//! top-level module, and a `crate::` path (a `use crate::{...}` group, a
//! `super::super` that climbs out of its module, a macro exported at the
//! crate root) may only name its own module or a lower layer. The layers
//! are read from the crate documentation in `src/lib.rs` (its line
//! `Layers, bottom up: ...`), so the documentation and this test cannot
//! disagree. Modules of one layer do not name each other, so the module
//! graph has no circle; the test checks that too.
//!
//! Reads the sources as text: comments, strings and character literals are
//! blanked before the paths are read.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

#[path = "util.rs"]
mod util;

/// Macros exported at the crate root (`#[macro_export]`) and the module
/// that defines them.
fn root_macros(src: &Path) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    for file in rust_files(src) {
        let text = blank(&std::fs::read_to_string(&file).unwrap());
        let module = module_path(src, &file);
        let toks = tokens(&text);
        for w in toks.windows(4) {
            if w[0] == "#" && w[1] == "[" && w[2] == "macro_export" && w[3] == "]" {
                let rest = toks.iter().skip_while(|t| !std::ptr::eq(*t, &w[3])).skip(1);
                let mut it = rest.skip_while(|t| *t != "macro_rules");
                it.next();
                it.next(); // `!`
                if let (Some(name), Some(top)) = (it.next(), module.first()) {
                    m.insert(name.clone(), top.clone());
                }
            }
        }
    }
    m
}

/// The layers of `src/lib.rs`'s documentation: `a | b, c | d` is three
/// layers, `b` and `c` side by side (the names in backquotes between two
/// bars; words in brackets beside them are descriptions).
fn layers(src: &Path) -> Vec<Vec<String>> {
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let doc: String = lib
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("//!"))
        .map(|l| l.trim())
        .collect::<Vec<_>>()
        .join(" ");
    let start = doc
        .find("Layers, bottom up:")
        .expect("src/lib.rs documents `Layers, bottom up: ...`")
        + "Layers, bottom up:".len();
    let end = doc[start..].find('.').map_or(doc.len(), |e| start + e);
    doc[start..end]
        .split('|')
        .map(|layer| {
            let names: Vec<String> = layer
                .split('`')
                .skip(1)
                .step_by(2)
                .map(str::to_string)
                .collect();
            assert!(
                !names.is_empty(),
                "layer {layer:?} names no `module` in src/lib.rs"
            );
            names
        })
        .collect()
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = util::files_below(dir);
    out.retain(|p| p.extension().is_some_and(|x| x == "rs"));
    out
}

/// `src/a/b.rs` and `src/a/b/mod.rs` are `[a, b]`; `src/lib.rs` is `[]`.
fn module_path(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" && stem != "main" {
        parts.push(stem.to_string());
    }
    parts
}

/// The text with comments, string literals and character literals replaced
/// by spaces (lines kept), so that only code is read.
fn blank(s: &str) -> String {
    let b: Vec<char> = s.chars().collect();
    let mut out = String::with_capacity(s.len());
    let mut i = 0;
    let keep = |c: char| if c == '\n' { '\n' } else { ' ' };
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == '/' && b.get(i + 1) == Some(&'*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if b[i] == '*' && b.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(keep(b[i]));
                    i += 1;
                }
            }
        } else if c == 'r' && (next == Some('"') || next == Some('#')) && !ident_before(&b, i) {
            // A raw string: r"...", r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == '"' && (0..hashes).all(|h| b.get(j + 1 + h) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            for &ch in &b[i..j.min(b.len())] {
                out.push(keep(ch));
            }
            i = j;
        } else if c == '"' {
            out.push(' ');
            i += 1;
            while i < b.len() && b[i] != '"' {
                if b[i] == '\\' {
                    out.push(' ');
                    i += 1;
                }
                if i < b.len() {
                    out.push(keep(b[i]));
                    i += 1;
                }
            }
            out.push(' ');
            i += 1;
        } else if c == '\'' {
            // A character literal ('x', '\n', '\u{..}') or a lifetime ('a).
            let end = if next == Some('\\') {
                (i + 2..b.len()).find(|&j| b[j] == '\'')
            } else if b.get(i + 2) == Some(&'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) => {
                    for _ in i..=e {
                        out.push(' ');
                    }
                    i = e + 1;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn ident_before(b: &[char], i: usize) -> bool {
    i > 0 && (b[i - 1].is_alphanumeric() || b[i - 1] == '_')
}

fn tokens(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    for c in s.chars() {
        if c.is_alphanumeric() || c == '_' || c == '$' {
            cur.push(c);
        } else {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            if !c.is_whitespace() {
                out.push(c.to_string());
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// A module a file's path names: the top-level module, the path as written,
/// and whether it stands in a `#[cfg(test)]` module.
struct Named {
    module: String,
    written: String,
    in_test: bool,
}

/// The top-level modules a file's paths name.
fn named_modules(module: &[String], text: &str, macros: &BTreeMap<String, String>) -> Vec<Named> {
    let toks = tokens(text);
    let mut out: Vec<Named> = Vec::new();
    // Inline modules (`mod tests { ... }`) deepen `super`: their brace
    // depth, and whether `#[cfg(test)]` gates them.
    let mut inline: Vec<(usize, bool)> = Vec::new();
    let push = |out: &mut Vec<Named>, inline: &[(usize, bool)], m: String, w: String| {
        let in_test = inline.iter().any(|&(_, t)| t);
        out.push(Named {
            module: m,
            written: w,
            in_test,
        });
    };
    let mut depth = 0usize;
    let mut i = 0;
    while i < toks.len() {
        let t = toks[i].as_str();
        match t {
            "{" => depth += 1,
            "}" => {
                depth = depth.saturating_sub(1);
                if inline.last().is_some_and(|&(d, _)| d == depth) {
                    inline.pop();
                }
            }
            "mod" if toks.get(i + 2).is_some_and(|t| t == "{") => {
                let gated = i >= 7 && toks[i - 7..i].concat() == "#[cfg(test)]";
                inline.push((depth, gated));
            }
            _ => {}
        }
        let is_sep =
            |k: usize| toks.get(k) == Some(&":".into()) && toks.get(k + 1) == Some(&":".into());
        if (t == "crate" || t == "$crate") && is_sep(i + 1) && (i == 0 || !is_sep_before(&toks, i))
        {
            let first = &toks[i + 3];
            let written = format!(
                "crate::{}",
                toks[i + 3..].iter().take(6).cloned().collect::<String>()
            );
            if first == "{" {
                for name in group_heads(&toks, i + 3) {
                    push(&mut out, &inline, name, written.clone());
                }
            } else if toks.get(i + 4).is_some_and(|t| t == "!") {
                if let Some(m) = macros.get(first) {
                    push(&mut out, &inline, m.clone(), written);
                }
            } else {
                push(&mut out, &inline, first.clone(), written);
            }
        }
        if t == "super" && is_sep(i + 1) && (i == 0 || !is_sep_before(&toks, i)) {
            let mut supers = 1usize;
            let mut k = i + 3;
            while toks.get(k).is_some_and(|t| t == "super") && is_sep(k + 1) {
                supers += 1;
                k += 3;
            }
            // `super` first leaves the inline modules, then the file's.
            let file_supers = supers.saturating_sub(inline.len());
            if file_supers >= module.len() && supers > inline.len() {
                let written = path_text(&toks[i..]);
                if file_supers > module.len() {
                    push(&mut out, &inline, "<above the crate>".into(), written);
                } else if toks[k] == "{" {
                    for name in group_heads(&toks, k) {
                        push(&mut out, &inline, name, written.clone());
                    }
                } else {
                    push(&mut out, &inline, toks[k].clone(), written);
                }
            }
        }
        i += 1;
    }
    out
}

/// The path as written: its segments up to the first other token.
fn path_text(toks: &[String]) -> String {
    toks.iter()
        .take_while(|t| {
            t == &":"
                || t.chars()
                    .all(|c| c.is_alphanumeric() || c == '_' || c == '$')
        })
        .map(String::as_str)
        .collect::<String>()
        .replace('$', "")
}

fn is_sep_before(toks: &[String], i: usize) -> bool {
    i >= 2 && toks[i - 1] == ":" && toks[i - 2] == ":"
}

/// The first segment of every entry of the `{ ... }` group opening at `open`.
fn group_heads(toks: &[String], open: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut depth = 0;
    let mut expect = true;
    for t in &toks[open..] {
        match t.as_str() {
            "{" => {
                depth += 1;
                if depth == 1 {
                    expect = true;
                }
            }
            "}" => {
                depth -= 1;
                if depth == 0 {
                    break;
                }
            }
            "," if depth == 1 => expect = true,
            _ if depth == 1 && expect => {
                if t != "self" {
                    out.push(t.clone());
                }
                expect = false;
            }
            _ => {}
        }
    }
    out
}

/// The one exception: a `#[cfg(test)]` module (compiled into no build of
/// the library) may take synthetic test material, rendered depth and bodies,
/// from the studio above it. The tracker's unit tests do.
const TEST_MATERIAL: &[&str] = &["studio"];

#[test]
fn modules_name_only_lower_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let layers = layers(&src);
    let rank: BTreeMap<&str, usize> = layers
        .iter()
        .enumerate()
        .flat_map(|(r, l)| l.iter().map(move |m| (m.as_str(), r)))
        .collect();
    let macros = root_macros(&src);
    let mut wrong = Vec::new();
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in rust_files(&src) {
        let module = module_path(&src, &file);
        let rel = file.strip_prefix(&src).unwrap().display().to_string();
        if rel == "main.rs" {
            continue; // the binary, above every layer
        }
        let Some(top) = module.first() else {
            continue; // lib.rs declares the modules
        };
        let Some(&own) = rank.get(top.as_str()) else {
            wrong.push(format!(
                "src/{rel}: module `{top}` is in no layer of src/lib.rs"
            ));
            continue;
        };
        let text = blank(&std::fs::read_to_string(&file).unwrap());
        for Named {
            module: named,
            written,
            in_test,
        } in named_modules(&module, &text, &macros)
        {
            if &named == top {
                continue;
            }
            if in_test && TEST_MATERIAL.contains(&named.as_str()) {
                continue;
            }
            graph.entry(top.clone()).or_default().insert(named.clone());
            match rank.get(named.as_str()) {
                Some(&r) if r < own => {}
                Some(&r) if r == own => wrong.push(format!(
                    "src/{rel}: `{written}` names `{named}`, beside `{top}` in the same layer"
                )),
                Some(_) => wrong.push(format!(
                    "src/{rel}: `{written}` names `{named}`, a layer above `{top}`"
                )),
                None => wrong.push(format!(
                    "src/{rel}: `{written}` names `{named}`, which is in no layer"
                )),
            }
        }
    }
    wrong.sort();
    wrong.dedup();
    assert!(
        wrong.is_empty(),
        "{} upward or sideways module references:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
    // No circle: a depth-first search finds no edge back into its path.
    fn visit<'a>(
        m: &'a str,
        g: &'a BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<&'a str>,
        done: &mut BTreeSet<&'a str>,
    ) {
        if done.contains(m) {
            return;
        }
        if let Some(p) = path.iter().position(|x| *x == m) {
            panic!("import circle: {} -> {m}", path[p..].join(" -> "));
        }
        path.push(m);
        for n in g.get(m).into_iter().flatten() {
            visit(n, g, path, done);
        }
        path.pop();
        done.insert(m);
    }
    let mut done = BTreeSet::new();
    for m in graph.keys() {
        visit(m, &graph, &mut Vec::new(), &mut done);
    }
}

#[test]
fn the_reader_sees_through_comments_strings_and_groups() {
    let macros = BTreeMap::from([("outln".to_string(), "util".to_string())]);
    let text = blank(
        "// crate::kiosk::x\nlet s = \"crate::cli::y\"; let c = '{';\n\
         use crate::{skeleton::Joint, imaging::{a, b}};\n\
         fn f<'a>() { crate::outln!(\"x\"); }\n\
         mod inner { use super::super::super::hw::X; }\n\
         #[cfg(test)] mod tests { use crate::studio::Y; }\n",
    );
    let named: Vec<(String, bool)> =
        named_modules(&["garment".into(), "reader".into()], &text, &macros)
            .into_iter()
            .map(|n| (n.module, n.in_test))
            .collect();
    let named: Vec<(&str, bool)> = named.iter().map(|(m, t)| (m.as_str(), *t)).collect();
    assert_eq!(
        named,
        [
            ("skeleton", false),
            ("imaging", false),
            ("util", false),
            ("hw", false),
            ("studio", true)
        ]
    );
}
