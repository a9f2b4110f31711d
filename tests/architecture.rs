//! The floors of docs/ARCHITECTURE.md hold: no import circle among `src/`'s modules, and each
//! floor imports only what stands below it. The test reads the source, not the compiled crate:
//! it resolves every `use` and every `crate::`/`super::`/`self::` path (and paths through a
//! module named by a `use` or a child module) to the module file that defines the item, so a
//! re-export cannot hide an edge. A module's uses of its own descendants (its parts, and the
//! facade `pub use` of them) are not edges; its parts' uses of it are. `#[cfg(test)]` items and
//! `src/bin/` are left out.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::fs;
use std::path::Path;

/// Floors that may import only these modules (and their descendants).
const ONLY: &[(&str, &[&str])] = &[("vulkan", &["vulkan", "error"])];

/// Imports that may not occur: (importer, imported, why).
const FORBIDDEN: &[(&str, &str, &str)] = &[
    ("scene", "render", "the scene file is below the renderers"),
    ("scene", "vulkan", "the scene file is below the device"),
    (
        "scene",
        "target",
        "the scene file is below the render targets",
    ),
    (
        "render",
        "reference",
        "the renderers are not built on the CPU reference",
    ),
    ("volume", "render", "volumes are below the renderers"),
    (
        "transfer",
        "render",
        "transfer functions are below the renderers",
    ),
];

/// The headless driver, and the only floors above it (in `src/`; the binary stands on all).
const TOP: &str = "headless";
const ABOVE_TOP: &[&str] = &["headless", "testing"];

/// The crates only the command line uses (Cargo.toml's `cli` and `viewer` features): the
/// library names none of them, so it builds and works without them.
const CLI_ONLY_CRATES: &[&str] = &[
    "clap",
    "plotters",
    "indicatif",
    "dirs",
    "signal_hook",
    "winit",
    "ash_window",
    "raw_window_handle",
];

/// A module's path below `crate` ("" is the crate root), as segments.
type Module = String;

fn within(module: &str, floor: &str) -> bool {
    module == floor || module.starts_with(&format!("{floor}::"))
}

/// `text` with comments, string and character literals blanked (newlines kept).
fn strip(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let mut out = c.clone();
    let blank = |out: &mut Vec<char>, from: usize, to: usize| {
        for ch in &mut out[from..to] {
            if *ch != '\n' {
                *ch = ' ';
            }
        }
    };
    let ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    let mut i = 0;
    while i < c.len() {
        let prev_ident = i > 0 && ident(c[i - 1]);
        if c[i] == '/' && c.get(i + 1) == Some(&'/') {
            let end = (i..c.len()).find(|&j| c[j] == '\n').unwrap_or(c.len());
            blank(&mut out, i, end);
            i = end;
        } else if c[i] == '/' && c.get(i + 1) == Some(&'*') {
            let (mut depth, mut j) = (1, i + 2);
            while j < c.len() && depth > 0 {
                if c[j] == '/' && c.get(j + 1) == Some(&'*') {
                    depth += 1;
                    j += 1;
                } else if c[j] == '*' && c.get(j + 1) == Some(&'/') {
                    depth -= 1;
                    j += 1;
                }
                j += 1;
            }
            blank(&mut out, i, j);
            i = j;
        } else if c[i] == 'r'
            && !prev_ident
            && matches!(c.get(i + 1), Some('"') | Some('#'))
            && (i + 1..c.len()).find(|&j| c[j] != '#').map(|j| c[j]) == Some('"')
        {
            let hashes = (i + 1..c.len()).take_while(|&j| c[j] == '#').count();
            let open = i + 1 + hashes;
            let mut j = open + 1;
            while j < c.len() && !(c[j] == '"' && (1..=hashes).all(|k| c.get(j + k) == Some(&'#')))
            {
                j += 1;
            }
            let end = (j + 1 + hashes).min(c.len());
            blank(&mut out, i, end);
            i = end;
        } else if c[i] == '"' {
            let mut j = i + 1;
            while j < c.len() && c[j] != '"' {
                j += if c[j] == '\\' { 2 } else { 1 };
            }
            blank(&mut out, i, (j + 1).min(c.len()));
            i = j + 1;
        } else if c[i] == '\'' && c.get(i + 1) == Some(&'\\') {
            let j = (i + 2..c.len()).find(|&j| c[j] == '\'').unwrap_or(c.len());
            blank(&mut out, i, (j + 1).min(c.len()));
            i = j + 1;
        } else if c[i] == '\'' && c.get(i + 2) == Some(&'\'') {
            blank(&mut out, i, i + 3);
            i += 3;
        } else {
            i += 1;
        }
    }
    out.into_iter().collect()
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    Path,
    Punct(char),
}

/// Tokens with their line numbers.
fn tokens(code: &str) -> Vec<(Tok, usize)> {
    let c: Vec<char> = code.chars().collect();
    let (mut out, mut line, mut i) = (Vec::new(), 1, 0);
    while i < c.len() {
        if c[i] == '\n' {
            line += 1;
            i += 1;
        } else if c[i].is_whitespace() {
            i += 1;
        } else if c[i].is_alphanumeric() || c[i] == '_' {
            let start = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            out.push((Tok::Ident(c[start..i].iter().collect()), line));
        } else if c[i] == ':' && c.get(i + 1) == Some(&':') {
            out.push((Tok::Path, line));
            i += 2;
        } else {
            out.push((Tok::Punct(c[i]), line));
            i += 1;
        }
    }
    out
}

/// The token index just past the item starting at `i`: to its `;`, or past its `{...}` block.
fn item_end(toks: &[(Tok, usize)], mut i: usize) -> usize {
    let mut depth = 0i32;
    while i < toks.len() {
        match toks[i].0 {
            Tok::Punct('(') | Tok::Punct('[') => depth += 1,
            Tok::Punct(')') | Tok::Punct(']') => depth -= 1,
            Tok::Punct(';') if depth == 0 => return i + 1,
            Tok::Punct('{') if depth == 0 => {
                let mut braces = 0;
                while i < toks.len() {
                    match toks[i].0 {
                        Tok::Punct('{') => braces += 1,
                        Tok::Punct('}') => {
                            braces -= 1;
                            if braces == 0 {
                                return i + 1;
                            }
                        }
                        _ => {}
                    }
                    i += 1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    i
}

/// One name a `use` binds: the path it names, and the name (`None` for a glob).
#[derive(Debug)]
struct Leaf {
    path: Vec<String>,
    name: Option<String>,
}

fn use_tree(toks: &[Tok], i: &mut usize, prefix: Vec<String>, out: &mut Vec<Leaf>) {
    match toks.get(*i) {
        Some(Tok::Punct('{')) => {
            *i += 1;
            while !matches!(toks.get(*i), Some(Tok::Punct('}')) | None) {
                use_tree(toks, i, prefix.clone(), out);
                if toks.get(*i) == Some(&Tok::Punct(',')) {
                    *i += 1;
                }
            }
            *i += 1;
        }
        Some(Tok::Punct('*')) => {
            *i += 1;
            out.push(Leaf {
                path: prefix,
                name: None,
            });
        }
        Some(Tok::Ident(id)) if id == "self" && !prefix.is_empty() => {
            *i += 1;
            let name = prefix.last().cloned();
            out.push(Leaf { path: prefix, name });
        }
        Some(Tok::Ident(id)) => {
            let mut path = prefix;
            path.push(id.clone());
            *i += 1;
            if toks.get(*i) == Some(&Tok::Path) {
                *i += 1;
                use_tree(toks, i, path, out);
            } else if toks.get(*i) == Some(&Tok::Ident("as".into())) {
                let name = match toks.get(*i + 1) {
                    Some(Tok::Ident(alias)) => alias.clone(),
                    _ => String::from("_"),
                };
                *i += 2;
                out.push(Leaf {
                    path,
                    name: Some(name),
                });
            } else {
                let name = path.last().cloned();
                out.push(Leaf { path, name });
            }
        }
        _ => *i += 1,
    }
}

/// A path in the source: where it is, its segments, and whether it is a `pub use`.
struct Mention {
    line: usize,
    path: Vec<String>,
    glob: bool,
    reexport: bool,
}

struct Source {
    file: String,
    /// Uses (with the names they bind) and paths in code.
    uses: Vec<(Leaf, Mention)>,
    code: Vec<Mention>,
    /// Every name in the code, to tell which of a glob's names are used.
    names: BTreeSet<String>,
}

fn module_of(rel: &Path) -> Module {
    let mut segs: Vec<String> = rel
        .with_extension("")
        .iter()
        .map(|s| s.to_string_lossy().into_owned())
        .collect();
    if matches!(segs.last().map(String::as_str), Some("mod") | Some("lib")) {
        segs.pop();
    }
    segs.join("::")
}

fn parse(file: String, text: &str, test_children: &mut BTreeSet<String>) -> Source {
    let all = tokens(&strip(text));
    // Drop `#[cfg(test)]` items (and note `#[cfg(test)] mod name;` files).
    let mut toks = Vec::new();
    let mut i = 0;
    while i < all.len() {
        let cfg_test = ["#", "[", "cfg", "(", "test", ")", "]"];
        let is_cfg = |at: usize| {
            cfg_test
                .iter()
                .enumerate()
                .all(|(k, want)| match all.get(at + k) {
                    Some((Tok::Ident(s), _)) => s == want,
                    Some((Tok::Punct(p), _)) => p.to_string() == *want,
                    _ => false,
                })
        };
        if is_cfg(i) {
            let mut j = i + cfg_test.len();
            while all.get(j).map(|t| &t.0) == Some(&Tok::Punct('#')) {
                j = item_end(&all, j + 1) - 1;
                j += 1;
            }
            let end = item_end(&all, j);
            let item: Vec<&Tok> = all[j..end].iter().map(|t| &t.0).collect();
            if let [.., Tok::Ident(m), Tok::Ident(name), Tok::Punct(';')] = item.as_slice() {
                if m == "mod" {
                    test_children.insert(name.clone());
                }
            }
            i = end;
        } else {
            toks.push(all[i].clone());
            i += 1;
        }
    }
    let (mut uses, mut code) = (Vec::new(), Vec::new());
    let mut i = 0;
    while i < toks.len() {
        let prev = i.checked_sub(1).map(|p| &toks[p].0);
        match &toks[i].0 {
            Tok::Ident(kw) if kw == "use" && prev != Some(&Tok::Path) => {
                let reexport = toks[..i]
                    .iter()
                    .rev()
                    .map(|t| &t.0)
                    .take_while(|t| {
                        !matches!(t, Tok::Punct(';') | Tok::Punct('}') | Tok::Punct('{'))
                    })
                    .any(|t| *t == Tok::Ident("pub".into()));
                let end = item_end(&toks, i);
                let body: Vec<Tok> = toks[i + 1..end].iter().map(|t| t.0.clone()).collect();
                let mut leaves = Vec::new();
                let mut k = 0;
                use_tree(&body, &mut k, Vec::new(), &mut leaves);
                for leaf in leaves {
                    let mention = Mention {
                        line: toks[i].1,
                        path: leaf.path.clone(),
                        glob: leaf.name.is_none(),
                        reexport,
                    };
                    uses.push((leaf, mention));
                }
                i = end;
            }
            Tok::Ident(start)
                if toks.get(i + 1).map(|t| &t.0) == Some(&Tok::Path)
                    && !matches!(prev, Some(Tok::Path) | Some(Tok::Punct('$'))) =>
            {
                let mut path = vec![start.clone()];
                let mut j = i + 1;
                while toks.get(j).map(|t| &t.0) == Some(&Tok::Path) {
                    match toks.get(j + 1).map(|t| &t.0) {
                        Some(Tok::Ident(seg)) => path.push(seg.clone()),
                        _ => break,
                    }
                    j += 2;
                }
                code.push(Mention {
                    line: toks[i].1,
                    path,
                    glob: false,
                    reexport: false,
                });
                i = j;
            }
            _ => i += 1,
        }
    }
    let names = toks
        .iter()
        .filter_map(|(t, _)| match t {
            Tok::Ident(name) => Some(name.clone()),
            _ => None,
        })
        .collect();
    Source {
        file,
        uses,
        code,
        names,
    }
}

struct Crate {
    sources: BTreeMap<Module, Source>,
}

impl Crate {
    fn load(src: &Path) -> Crate {
        let mut files = Vec::new();
        let mut dirs = vec![src.to_path_buf()];
        while let Some(dir) = dirs.pop() {
            for entry in fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() && path != src.join("bin") {
                    dirs.push(path);
                } else if path.extension().is_some_and(|e| e == "rs") {
                    files.push(path);
                }
            }
        }
        let mut sources = BTreeMap::new();
        let mut test_only = BTreeSet::new();
        for path in files {
            let rel = path.strip_prefix(src).unwrap();
            let module = module_of(rel);
            let mut children = BTreeSet::new();
            let text = fs::read_to_string(&path).unwrap();
            let source = parse(format!("src/{}", rel.display()), &text, &mut children);
            for child in children {
                test_only.insert(join(&module, &child));
            }
            sources.insert(module, source);
        }
        sources.retain(|m, _| !test_only.iter().any(|t| within(m, t)));
        Crate { sources }
    }

    fn is_module(&self, segs: &[String]) -> bool {
        self.sources.contains_key(&segs.join("::"))
    }

    /// `path` as written in `module`, made absolute; `None` for another crate's.
    fn absolute(&self, module: &str, path: &[String]) -> Option<Vec<String>> {
        let mut here: Vec<String> = if module.is_empty() {
            Vec::new()
        } else {
            module.split("::").map(String::from).collect()
        };
        let mut rest = path;
        match rest.first().map(String::as_str) {
            Some("crate") => return Some(rest[1..].to_vec()),
            Some("self") => rest = &rest[1..],
            Some("super") => {
                while rest.first().map(String::as_str) == Some("super") {
                    here.pop();
                    rest = &rest[1..];
                }
            }
            Some(first) => {
                let mut child = here.clone();
                child.push(first.to_string());
                if !self.is_module(&child) {
                    let alias = self.sources.get(module)?.uses.iter().find(|(leaf, m)| {
                        leaf.name.as_deref() == Some(first)
                            && m.path.first().map(String::as_str) != Some(first)
                    })?;
                    let target = self.absolute(module, &alias.0.path)?;
                    if !self.is_module(&target) {
                        return None;
                    }
                    return Some(
                        target
                            .into_iter()
                            .chain(rest[1..].iter().cloned())
                            .collect(),
                    );
                }
            }
            None => return None,
        }
        here.extend(rest.iter().cloned());
        Some(here)
    }

    /// The module that defines what `path` (absolute) names, through re-exports.
    fn defining(&self, path: &[String], depth: usize) -> Module {
        let n = (0..=path.len())
            .rev()
            .find(|&n| self.is_module(&path[..n]))
            .unwrap_or(0);
        let module = path[..n].join("::");
        if depth < 16 && n < path.len() {
            if let Some((leaf, _)) = self.sources[&module]
                .uses
                .iter()
                .find(|(leaf, m)| m.reexport && leaf.name.as_deref() == Some(path[n].as_str()))
            {
                if let Some(target) = self.absolute(&module, &leaf.path) {
                    let through: Vec<String> = target
                        .into_iter()
                        .chain(path[n + 1..].iter().cloned())
                        .collect();
                    return self.defining(&through, depth + 1);
                }
            }
        }
        module
    }

    /// Every edge: importer -> imported, with where it is written.
    fn edges(&self) -> BTreeMap<(Module, Module), Vec<String>> {
        let mut edges: BTreeMap<(Module, Module), Vec<String>> = BTreeMap::new();
        for (module, source) in &self.sources {
            let mentions = source.uses.iter().map(|(_, m)| m).chain(&source.code);
            for mention in mentions {
                let Some(abs) = self.absolute(module, &mention.path) else {
                    continue;
                };
                let mut targets = vec![self.defining(&abs, 0)];
                if mention.glob {
                    let globbed = &self.sources[&targets[0]];
                    for (leaf, m) in &globbed.uses {
                        let used = |name: &String| source.names.contains(name);
                        if let (true, Some(name)) =
                            (m.reexport, leaf.name.as_ref().filter(|n| used(n)))
                        {
                            let mut named = abs.clone();
                            named.push(name.clone());
                            targets.push(self.defining(&named, 0));
                        }
                    }
                }
                for target in targets {
                    // lib.rs's `pub use` (of `error`, of other crates) is the crate's facade.
                    let own = within(&target, module) || module.is_empty() && mention.reexport;
                    if !own {
                        edges
                            .entry((module.clone(), target))
                            .or_default()
                            .push(format!("{}:{}", source.file, mention.line));
                    }
                }
            }
        }
        edges
    }
}

fn join(module: &str, child: &str) -> String {
    if module.is_empty() {
        child.to_string()
    } else {
        format!("{module}::{child}")
    }
}

fn name(module: &str) -> &str {
    if module.is_empty() {
        "crate"
    } else {
        module
    }
}

/// The strongly connected components with more than one module (Tarjan).
fn cycles(nodes: &[Module], edges: &BTreeMap<(Module, Module), Vec<String>>) -> Vec<Vec<Module>> {
    struct State<'a> {
        next: BTreeMap<&'a str, Vec<&'a str>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on_stack: BTreeSet<&'a str>,
        out: Vec<Vec<Module>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        let i = s.index.len();
        s.index.insert(v, i);
        s.low.insert(v, i);
        s.stack.push(v);
        s.on_stack.insert(v);
        for w in s.next.get(v).cloned().unwrap_or_default() {
            if !s.index.contains_key(w) {
                visit(s, w);
                let low = s.low[v].min(s.low[w]);
                s.low.insert(v, low);
            } else if s.on_stack.contains(w) {
                let low = s.low[v].min(s.index[w]);
                s.low.insert(v, low);
            }
        }
        if s.low[v] == s.index[v] {
            let mut scc = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack.remove(w);
                scc.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if scc.len() > 1 {
                scc.sort();
                s.out.push(scc);
            }
        }
    }
    let mut s = State {
        next: BTreeMap::new(),
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        out: Vec::new(),
    };
    for (from, to) in edges.keys() {
        s.next.entry(from).or_default().push(to);
    }
    for v in nodes {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out.sort();
    s.out
}

fn load() -> (Crate, BTreeMap<(Module, Module), Vec<String>>) {
    let krate = Crate::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    let edges = krate.edges();
    (krate, edges)
}

fn describe(edges: &BTreeMap<(Module, Module), Vec<String>>, from: &str, to: &str) -> String {
    let at = &edges[&(from.to_string(), to.to_string())];
    format!("{} -> {} ({})", name(from), name(to), at.join(", "))
}

#[test]
fn no_import_circle_among_modules() {
    let (krate, edges) = load();
    let nodes: Vec<Module> = krate.sources.keys().cloned().collect();
    let mut report = String::new();
    for scc in cycles(&nodes, &edges) {
        writeln!(report, "circle among {}:", scc.join(", ")).unwrap();
        for ((from, to), _) in edges.iter() {
            if scc.contains(from) && scc.contains(to) {
                writeln!(report, "  {}", describe(&edges, from, to)).unwrap();
            }
        }
    }
    assert!(report.is_empty(), "import circles in src/:\n{report}");
}

#[test]
fn each_floor_imports_only_what_is_below_it() {
    let (_, edges) = load();
    let mut report = String::new();
    for (from, to) in edges.keys() {
        for (floor, allowed) in ONLY {
            if within(from, floor) && !allowed.iter().any(|a| within(to, a)) {
                let only = allowed.join(", ");
                writeln!(
                    report,
                    "{floor}/ imports only {only}: {}",
                    describe(&edges, from, to)
                )
                .unwrap();
            }
        }
        for (below, above, why) in FORBIDDEN {
            if within(from, below) && within(to, above) {
                writeln!(report, "{why}: {}", describe(&edges, from, to)).unwrap();
            }
        }
        if within(to, TOP) && !ABOVE_TOP.iter().any(|a| within(from, a)) {
            writeln!(
                report,
                "only {} stand above {TOP}/: {}",
                ABOVE_TOP.join(", "),
                describe(&edges, from, to)
            )
            .unwrap();
        }
    }
    assert!(report.is_empty(), "imports against the floors:\n{report}");
}

#[test]
fn the_library_needs_none_of_the_command_lines_crates() {
    let (krate, _) = load();
    let mut report = String::new();
    for (module, source) in &krate.sources {
        let mentions = source.uses.iter().map(|(_, m)| m).chain(&source.code);
        for mention in mentions {
            let first = mention.path.first().map(String::as_str);
            if let Some(name) = first.filter(|f| CLI_ONLY_CRATES.contains(f)) {
                writeln!(
                    report,
                    "{}:{} ({module}) uses {name}",
                    source.file, mention.line
                )
                .unwrap();
            }
        }
    }
    assert!(
        report.is_empty(),
        "the command line's crates belong to src/bin/dvr/:\n{report}"
    );
    // The experiments (`dvr bench`, `dvr sweep`) are the binary's (src/bin/dvr/bench/).
    assert!(!krate.sources.keys().any(|m| within(m, "bench")));
}

#[test]
fn the_reader_sees_the_imports_it_should() {
    let (krate, edges) = load();
    assert!(krate.sources.contains_key("vulkan::context"));
    assert!(
        !krate.sources.contains_key("scene::tests"),
        "cfg(test) files are left out"
    );
    let has = |from: &str, to: &str| edges.contains_key(&(from.to_string(), to.to_string()));
    // `crate::vulkan::Context` is re-exported by vulkan/mod.rs from vulkan/context/mod.rs.
    assert!(has("vulkan::buffer", "vulkan::context"));
    assert!(has("volume::texture", "vulkan::context"));
    // `crate::Error` is lib.rs's re-export of error.rs.
    assert!(edges.keys().any(|(_, to)| to == "error"));
    assert!(!edges.keys().any(|(from, _)| from.is_empty()));
}

#[test]
fn a_circle_through_a_reexport_is_found() {
    let src = std::env::temp_dir().join(format!("dvr-architecture-{}", std::process::id()));
    fs::create_dir_all(&src).unwrap();
    let files = [
        ("lib.rs", "mod a;\nmod b;\nmod c;\n"),
        ("a.rs", "use crate::c::C;\npub struct A(C);\n"),
        ("b.rs", "pub use crate::a::A;\n"),
        (
            "c.rs",
            "// crate::a::A is not an edge in a comment.\npub struct C(crate::b::A);\n",
        ),
    ];
    for (name, text) in files {
        fs::write(src.join(name), text).unwrap();
    }
    let krate = Crate::load(&src);
    let edges = krate.edges();
    fs::remove_dir_all(&src).unwrap();
    let nodes: Vec<Module> = krate.sources.keys().cloned().collect();
    let c_to_a = ("c".to_string(), "a".to_string());
    assert_eq!(edges[&c_to_a], ["src/c.rs:2"], "b's re-export leads to a");
    assert_eq!(cycles(&nodes, &edges), [["a", "c"]]);
}

/// What a method is lives in its row of the method table (`src/render/methods.rs`): no other
/// module of the library matches on a `Method` variant (a `Method::X =>` arm, or one in an
/// or-pattern), so that a new method cannot be forgotten by a fallback arm elsewhere. Values
/// (`method == Method::Reference`, `Method::ALL`) are not matches.
#[test]
fn only_the_method_table_matches_on_methods() {
    let (krate, _) = load();
    let mut report = String::new();
    for source in krate.sources.values() {
        if source.file == "src/render/methods.rs" {
            continue;
        }
        let text =
            fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(&source.file)).unwrap();
        let code = strip(&text);
        // Unit tests (an inline `mod tests { .. }`, the files' tail) may match as they like.
        let code = inline_test_module(&code).map_or(code.as_str(), |at| &code[..at]);
        for (at, _) in code.match_indices("Method::") {
            let rest = &code[at + "Method::".len()..];
            let variant: String = rest.chars().take_while(|c| c.is_alphanumeric()).collect();
            let after = rest[variant.len()..].trim_start();
            let arm =
                after.starts_with("=>") || (after.starts_with('|') && !after.starts_with("||"));
            // `Self::X` in model.rs's `methods!` expansion is written as `Self`, not `Method`.
            if arm && variant.chars().next().is_some_and(char::is_uppercase) {
                let line = code[..at].matches('\n').count() + 1;
                writeln!(report, "{}:{line}: Method::{variant}", source.file).unwrap();
            }
        }
    }
    assert!(
        report.is_empty(),
        "matches on Method outside src/render/methods.rs:\n{report}"
    );
}

/// Where `code`'s inline `#[cfg(test)] mod NAME {` starts, if it has one.
fn inline_test_module(code: &str) -> Option<usize> {
    code.match_indices("#[cfg(test)]")
        .map(|(at, _)| at)
        .find(|&at| {
            let rest = code[at + "#[cfg(test)]".len()..].trim_start();
            rest.strip_prefix("mod ").is_some_and(|rest| {
                let name_end = rest.find(|c: char| !(c.is_alphanumeric() || c == '_'));
                name_end.is_some_and(|end| rest[end..].trim_start().starts_with('{'))
            })
        })
}
