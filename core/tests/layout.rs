//! The crate's layout, checked: no import circles between the files of `core/src`, the wings
//! (top-level folders) import only the wings below them, and files stay small.
//!
//! The check reads the sources themselves (no compiler help): every `use` tree and every
//! `crate::…`, `super::…`, `self::…` path (and, in a folder's `mod.rs`, every path through a
//! child module) is resolved to the file that defines the module it names; a name a `mod.rs`
//! re-exports (`pub use child::Name`) is followed to the child. Comments and the test module
//! at the end of a file (`#[cfg(test)] mod tests`) are not dependencies of the layout.
//!
//! Run `cargo test -p uapa-core --test layout -- --nocapture` to see the wing graph.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The wings from the bottom up: a wing may import only wings listed before it.
const WINGS: &[&str] = &[
    "data",
    "io",
    "labels",
    "diagnostics",
    "envs",
    "policy",
    "prior",
    "align",
    "run",
    "report",
];

/// Lines a file may hold (the test module at its end not counted).
const MAX_LINES: usize = 600;

/// Files allowed over [`MAX_LINES`], each because splitting it would scatter one algorithm.
const LONG_FILES: &[(&str, &str)] = &[(
    "io/pickle.rs",
    "the restricted unpickler: one opcode machine and the values it builds, in one file that \
     the fuzz target compiles on its own (`#[path]`, std and thiserror only)",
)];

/// One source file as a module of the crate.
struct File {
    /// Path relative to `core/src`.
    rel: String,
    /// Module path (`["policy", "bc"]`; empty for `lib.rs`).
    module: Vec<String>,
    /// Whether the file is a folder's `mod.rs` (or `lib.rs`): its children are its own.
    is_dir: bool,
    /// The source, with comments and the trailing test module removed.
    code: String,
    /// Lines of the source without the trailing test module.
    lines: usize,
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            collect(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The part of a source that is not its trailing `#[cfg(test)] mod tests { … }`.
fn without_tests(src: &str) -> &str {
    let lines: Vec<&str> = src.lines().collect();
    let mut offset = 0;
    for (i, l) in lines.iter().enumerate() {
        if l.trim() == "#[cfg(test)]"
            && lines
                .get(i + 1)
                .is_some_and(|n| n.trim_start().starts_with("mod tests"))
        {
            return &src[..offset];
        }
        offset += l.len() + 1;
    }
    src
}

/// The code of a source without comments and without the contents of string and char
/// literals (so a `use` or `crate::` in a message is not read as an import).
fn strip_comments(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < c.len() {
        let next = c.get(i + 1).copied();
        if c[i] == '/' && next == Some('/') {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && next == Some('*') {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if c[i] == '\n' {
                        out.push('\n');
                    }
                    i += 1;
                }
            }
        } else if c[i] == 'r'
            && (next == Some('"') || next == Some('#'))
            && (i == 0 || !(c[i - 1].is_ascii_alphanumeric() || c[i - 1] == '_'))
        {
            // Raw string r"…" / r#"…"#.
            let mut j = i + 1;
            let mut hashes = 0;
            while j < c.len() && c[j] == '#' {
                hashes += 1;
                j += 1;
            }
            if c.get(j) != Some(&'"') {
                out.push(c[i]);
                i += 1;
                continue;
            }
            j += 1;
            'raw: while j < c.len() {
                if c[j] == '"' && (1..=hashes).all(|k| c.get(j + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break 'raw;
                }
                if c[j] == '\n' {
                    out.push('\n');
                }
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c[i] == '"' {
            i += 1;
            let start = i;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                } else if c[i] == '\n' {
                    out.push('\n');
                }
                i += 1;
            }
            // A path in a string is an import too (serde's `deserialize_with = "crate::…"`).
            let content: String = c[start..i.min(c.len())].iter().collect();
            let is_path = content.starts_with("crate::")
                && content
                    .chars()
                    .all(|x| x.is_ascii_alphanumeric() || x == '_' || x == ':');
            i += 1;
            if is_path {
                out.push(' ');
                out.push_str(&content);
                out.push(' ');
            } else {
                out.push_str("\"\"");
            }
        } else if c[i] == '\'' {
            // A char literal ('x', '\n', '\u{..}'), or a lifetime ('a), which is kept.
            if next == Some('\\') {
                let mut j = i + 2;
                while j < c.len() && c[j] != '\'' {
                    j += 1;
                }
                i = j + 1;
                out.push_str("' '");
            } else if c.get(i + 2) == Some(&'\'') {
                i += 3;
                out.push_str("' '");
            } else {
                out.push(c[i]);
                i += 1;
            }
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

fn load_files() -> Vec<File> {
    let root = src_dir();
    let mut paths = Vec::new();
    collect(&root, &mut paths);
    paths
        .into_iter()
        .map(|p| {
            let rel = p
                .strip_prefix(&root)
                .expect("under src")
                .to_string_lossy()
                .replace('\\', "/");
            let src = std::fs::read_to_string(&p).expect("source file");
            let body = without_tests(&src);
            let mut module: Vec<String> = rel
                .trim_end_matches(".rs")
                .split('/')
                .map(str::to_string)
                .collect();
            let is_dir = matches!(module.last().map(String::as_str), Some("mod" | "lib"));
            if is_dir {
                module.pop();
            }
            File {
                rel,
                module,
                is_dir,
                code: strip_comments(body),
                lines: body.lines().count(),
            }
        })
        .collect()
}

/// Expands a `use` tree (`a::{b, c::{d, self}}`) into its paths.
fn expand_use(tree: &str) -> Vec<Vec<String>> {
    fn split_top(s: &str) -> Vec<&str> {
        let (mut depth, mut start, mut parts) = (0, 0, Vec::new());
        for (i, c) in s.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    parts.push(&s[start..i]);
                    start = i + 1;
                }
                _ => {}
            }
        }
        parts.push(&s[start..]);
        parts
    }
    fn go(prefix: &[String], tree: &str, out: &mut Vec<Vec<String>>) {
        let tree = tree.trim();
        if tree.is_empty() {
            return;
        }
        if let Some(open) = tree.find('{') {
            let head: Vec<String> = tree[..open]
                .split("::")
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect();
            let inner = &tree[open + 1..tree.rfind('}').expect("closing brace")];
            let mut p = prefix.to_vec();
            p.extend(head);
            for part in split_top(inner) {
                go(&p, part, out);
            }
        } else {
            let tree = tree.split(" as ").next().unwrap_or(tree);
            let mut p = prefix.to_vec();
            for seg in tree.split("::").map(str::trim).filter(|s| !s.is_empty()) {
                if seg != "self" || p.is_empty() {
                    p.push(seg.to_string());
                }
            }
            out.push(p);
        }
    }
    let mut out = Vec::new();
    go(&[], tree, &mut out);
    out
}

/// The `use` statements of a source: (is `pub use`, tree text), and the code without them.
fn use_statements(code: &str) -> (Vec<(bool, String)>, String) {
    let mut uses = Vec::new();
    let mut rest = String::with_capacity(code.len());
    let mut i = 0;
    let bytes = code.as_bytes();
    while i < code.len() {
        let at_word = i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_');
        let tail = &code[i..];
        let (is_pub, skip) = if at_word && tail.starts_with("pub use ") {
            (true, 8)
        } else if at_word && tail.starts_with("pub(crate) use ") {
            (true, 15)
        } else if at_word && tail.starts_with("use ") {
            (false, 4)
        } else {
            let c = tail.chars().next().expect("char");
            rest.push(c);
            i += c.len_utf8();
            continue;
        };
        let end = tail.find(';').expect("use statement ends with ;");
        uses.push((is_pub, tail[skip..end].to_string()));
        i += end + 1;
    }
    (uses, rest)
}

/// Every `crate::…` / `super::…` / `self::…` path in code, and `child::…` for given children.
fn inline_paths(code: &str, children: &BTreeSet<String>) -> Vec<Vec<String>> {
    let is_ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let chars: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let boundary = i == 0 || !(is_ident(chars[i - 1]) || chars[i - 1] == ':');
        if boundary && is_ident(chars[i]) {
            let mut path = Vec::new();
            let mut j = i;
            loop {
                let s = j;
                while j < chars.len() && is_ident(chars[j]) {
                    j += 1;
                }
                path.push(chars[s..j].iter().collect::<String>());
                if j + 2 < chars.len()
                    && chars[j] == ':'
                    && chars[j + 1] == ':'
                    && is_ident(chars[j + 2])
                {
                    j += 2;
                } else {
                    break;
                }
            }
            let head = path[0].as_str();
            if path.len() > 1
                && (matches!(head, "crate" | "super" | "self") || children.contains(head))
            {
                out.push(path);
            }
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

struct Crate {
    files: Vec<File>,
    /// Module path → index into `files`.
    by_module: BTreeMap<Vec<String>, usize>,
    /// (module, name) → the module a `pub use` of that module takes `name` from.
    reexports: BTreeMap<(Vec<String>, String), Vec<String>>,
}

impl Crate {
    fn children(&self, module: &[String]) -> BTreeSet<String> {
        self.by_module
            .keys()
            .filter(|m| m.len() == module.len() + 1 && m.starts_with(module))
            .map(|m| m[module.len()].clone())
            .collect()
    }

    /// The absolute path a path written in `file` means, or `None` for another crate's.
    fn absolute(&self, file: &File, path: &[String]) -> Option<Vec<String>> {
        // `super` of a file module is its folder's module; of a `mod.rs`, the folder above.
        let mut base: Vec<String> = file.module.clone();
        let mut rest = path;
        match path.first().map(String::as_str) {
            Some("crate") => {
                base.clear();
                rest = &path[1..];
            }
            Some("self") => rest = &path[1..],
            Some("super") => {
                while rest.first().is_some_and(|s| s == "super") {
                    base.pop()?;
                    rest = &rest[1..];
                }
            }
            Some(head) if file.is_dir && self.children(&file.module).contains(head) => {}
            _ => return None,
        }
        base.extend(rest.iter().cloned());
        Some(base)
    }

    /// The file (module) an absolute path resolves to: the longest module prefix, followed
    /// through re-exports.
    fn resolve(&self, abs: &[String]) -> Option<usize> {
        let mut k = abs.len();
        while k > 0 && !self.by_module.contains_key(&abs[..k]) {
            k -= 1;
        }
        let module = abs[..k].to_vec();
        if let Some(name) = abs.get(k) {
            if let Some(target) = self.reexports.get(&(module.clone(), name.clone())) {
                if target != &module {
                    let mut t = target.clone();
                    t.push(name.clone());
                    return self.resolve(&t);
                }
            }
        }
        self.by_module.get(&module).copied()
    }

    fn load() -> Self {
        let files = load_files();
        let by_module = files
            .iter()
            .enumerate()
            .map(|(i, f)| (f.module.clone(), i))
            .collect();
        let mut c = Crate {
            files,
            by_module,
            reexports: BTreeMap::new(),
        };
        let mut reexports = BTreeMap::new();
        for f in &c.files {
            let (uses, _) = use_statements(&f.code);
            for (is_pub, tree) in uses.iter().filter(|(p, _)| *p) {
                let _ = is_pub;
                for p in expand_use(tree) {
                    if let Some(abs) = c.absolute(f, &p) {
                        let name = abs.last().expect("non-empty").clone();
                        let mut from = abs.clone();
                        from.pop();
                        reexports.insert((f.module.clone(), name), from);
                    }
                }
            }
        }
        c.reexports = reexports;
        c
    }

    /// Edges file → files it imports (not itself; `lib.rs` declares, it imports nothing).
    fn edges(&self) -> Vec<BTreeSet<usize>> {
        self.files
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let mut to = BTreeSet::new();
                if f.module.is_empty() {
                    return to;
                }
                let (uses, rest) = use_statements(&f.code);
                let mut paths: Vec<Vec<String>> = uses
                    .iter()
                    // A folder's re-exports are aliases, followed where they are used.
                    .filter(|(is_pub, _)| !(*is_pub && f.is_dir))
                    .flat_map(|(_, t)| expand_use(t))
                    .collect();
                let children = if f.is_dir {
                    self.children(&f.module)
                } else {
                    BTreeSet::new()
                };
                paths.extend(inline_paths(&rest, &children));
                for p in paths {
                    if let Some(j) = self.absolute(f, &p).and_then(|a| self.resolve(&a)) {
                        if j != i {
                            to.insert(j);
                        }
                    }
                }
                to
            })
            .collect()
    }
}

/// Strongly connected components with more than one file (Tarjan).
fn circles(edges: &[BTreeSet<usize>]) -> Vec<Vec<usize>> {
    struct T<'a> {
        edges: &'a [BTreeSet<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn visit(t: &mut T, v: usize) {
        t.index[v] = Some(t.next);
        t.low[v] = t.next;
        t.next += 1;
        t.stack.push(v);
        t.on[v] = true;
        for &w in t.edges[v].iter() {
            match t.index[w] {
                None => {
                    visit(t, w);
                    t.low[v] = t.low[v].min(t.low[w]);
                }
                Some(iw) if t.on[w] => t.low[v] = t.low[v].min(iw),
                _ => {}
            }
        }
        if Some(t.low[v]) == t.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = t.stack.pop().expect("stack");
                t.on[w] = false;
                comp.push(w);
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let n = edges.len();
    let mut t = T {
        edges,
        index: vec![None; n],
        low: vec![0; n],
        on: vec![false; n],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..n {
        if t.index[v].is_none() {
            visit(&mut t, v);
        }
    }
    t.out
}

#[test]
fn no_import_circles_between_files() {
    let c = Crate::load();
    let edges = c.edges();
    let found = circles(&edges);
    let text: Vec<String> = found
        .iter()
        .map(|comp| {
            let inner: Vec<String> = comp
                .iter()
                .flat_map(|&a| {
                    edges[a]
                        .iter()
                        .filter(|b| comp.contains(b))
                        .map(move |&b| (a, b))
                })
                .map(|(a, b)| format!("{} → {}", c.files[a].rel, c.files[b].rel))
                .collect();
            inner.join(", ")
        })
        .collect();
    assert!(
        found.is_empty(),
        "import circles between files of core/src:\n  {}",
        text.join("\n  ")
    );
}

#[test]
fn wings_import_only_wings_below_them() {
    let c = Crate::load();
    let edges = c.edges();
    let rank = |f: &File| {
        f.module
            .first()
            .and_then(|w| WINGS.iter().position(|x| x == w))
    };
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut upward = Vec::new();
    for (i, f) in c.files.iter().enumerate() {
        if f.module.is_empty() {
            continue;
        }
        let Some(ri) = rank(f) else {
            upward.push(format!(
                "{} is not in a wing (wings: {})",
                f.rel,
                WINGS.join(", ")
            ));
            continue;
        };
        for &j in &edges[i] {
            let g = &c.files[j];
            let Some(rj) = rank(g) else { continue };
            if rj != ri {
                graph
                    .entry(WINGS[ri].to_string())
                    .or_default()
                    .insert(WINGS[rj].to_string());
            }
            if rj > ri {
                upward.push(format!("{} → {}", f.rel, g.rel));
            }
        }
    }
    println!("wing graph (a wing → the wings it imports):");
    for w in WINGS {
        let to: Vec<&str> = graph
            .get(*w)
            .map(|s| s.iter().map(String::as_str).collect())
            .unwrap_or_default();
        println!("  {w:12} → {}", to.join(", "));
    }
    assert!(
        upward.is_empty(),
        "imports against the wing order ({}):\n  {}",
        WINGS.join(" → "),
        upward.join("\n  ")
    );
}

#[test]
fn every_wing_has_a_module_doc() {
    for w in WINGS {
        let p = src_dir().join(w).join("mod.rs");
        let src = std::fs::read_to_string(&p)
            .unwrap_or_else(|e| panic!("wing {w}: reading {}: {e}", p.display()));
        let doc: Vec<&str> = src.lines().take_while(|l| l.starts_with("//!")).collect();
        assert!(
            doc.len() >= 3,
            "{}: a wing's mod.rs starts with a module doc saying what it holds and what it \
             may import ({} doc lines found)",
            p.display(),
            doc.len()
        );
        assert!(
            doc.iter().any(|l| l.contains("import")),
            "{}: the module doc should say what the wing may import",
            p.display()
        );
    }
}

#[test]
fn files_stay_small() {
    let c = Crate::load();
    let long: Vec<String> = c
        .files
        .iter()
        .filter(|f| f.lines > MAX_LINES && !LONG_FILES.iter().any(|(p, _)| *p == f.rel))
        .map(|f| format!("{}: {} lines", f.rel, f.lines))
        .collect();
    assert!(
        long.is_empty(),
        "files of core/src over {MAX_LINES} lines (without their test module); split them by \
         responsibility or name them in LONG_FILES with the reason:\n  {}",
        long.join("\n  ")
    );
}

#[test]
fn the_checker_sees_a_circle_and_a_reexport() {
    // The parser itself, on the shapes it must understand.
    assert_eq!(
        expand_use("crate::io::{self, d4rl::{A, B as C}, ReadError}"),
        vec![
            vec!["crate", "io"],
            vec!["crate", "io", "d4rl", "A"],
            vec!["crate", "io", "d4rl", "B"],
            vec!["crate", "io", "ReadError"],
        ]
    );
    let none = BTreeSet::new();
    assert_eq!(
        inline_paths(
            "let x = super::gmm::fit(a); crate::io::sha(b); foo::bar()",
            &none
        ),
        vec![vec!["super", "gmm", "fit"], vec!["crate", "io", "sha"],]
    );
    let edges = vec![
        BTreeSet::from([1]),
        BTreeSet::from([2]),
        BTreeSet::from([0]),
        BTreeSet::new(),
    ];
    assert_eq!(circles(&edges), vec![vec![0, 1, 2]]);
}
