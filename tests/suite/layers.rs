//! The layering of `src/`: every module imports only from layers below its own (docs/design.md).
//! The test reads the sources, so that an upward import fails `cargo test` with the file,
//! the line and the two layers named.

use std::path::{Path, PathBuf};

/// The layers from the bottom, each with its top-level modules. A module may use modules of
/// lower layers only; modules of one layer do not use each other (submodules of one module
/// use each other freely). Items of the crate root count as their module's.
const LAYERS: &[(&str, &[&str])] = &[
    ("foundations", &["error", "simd"]),
    ("leaves", &["atomic", "ffi", "memory", "transfer"]),
    ("volumes", &["volume"]),
    ("renderer", &["render"]),
    ("output files", &["output"]),
    ("animation", &["anim"]),
    ("scene mirror", &["scene"]),
    ("planner", &["plan"]),
    ("application", &["job", "tools"]),
    ("command line", &["cli"]),
];

/// Items at the crate root (exported macros, re-exports), and the module that defines each.
const ROOT_ITEMS: &[(&str, &str)] = &[
    ("with_grid", "volume"),
    ("with_voxels", "volume"),
    ("map_voxels", "volume"),
    ("Error", "error"),
    ("ErrorKind", "error"),
    ("Result", "error"),
];

/// The module that `name` (after `crate::`) belongs to.
fn owner(name: &str) -> &str {
    ROOT_ITEMS
        .iter()
        .find(|(item, _)| *item == name)
        .map_or(name, |(_, module)| module)
}

fn layer_of(module: &str) -> Option<usize> {
    let module = owner(module);
    LAYERS
        .iter()
        .position(|(_, modules)| modules.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The line without its comment and with its string literals emptied (a rough lexer that
/// is enough for this code base: no raw strings spanning `crate::` text).
fn code_of(line: &str) -> String {
    let mut out = String::new();
    let mut chars = line.chars().peekable();
    let mut in_string = false;
    while let Some(c) = chars.next() {
        match (in_string, c) {
            (false, '/') if chars.peek() == Some(&'/') => break,
            (false, '"') => in_string = true,
            (true, '\\') => {
                chars.next();
            }
            (true, '"') => in_string = false,
            (false, c) => out.push(c),
            (true, _) => {}
        }
    }
    out
}

/// The top-level modules a line of code names through `crate::` (or `volbatch::` in the
/// binary).
fn named_modules(code: &str, root: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find(root) {
        let before = rest[..at].chars().last();
        let after = &rest[at + root.len()..];
        if !before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            let name: String = after
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                found.push(name);
            }
        }
        rest = after;
    }
    found
}

/// Every upward or sideways import in `src/`, as messages.
fn violations() -> Vec<String> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut found = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        // The crate root declares the modules; the binary sits on top of everything.
        let (own, root) = match top.as_str() {
            "lib" => continue,
            "main" => (LAYERS.len(), "volbatch::"),
            _ => match layer_of(&top) {
                Some(l) => (l, "crate::"),
                None => {
                    found.push(format!(
                        "src/{}: module `{top}` is in no layer of tests/suite/layers.rs",
                        rel.display()
                    ));
                    continue;
                }
            },
        };
        let text = std::fs::read_to_string(file).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = code_of(line);
            for module in named_modules(&code, root) {
                if owner(&module) == top {
                    continue;
                }
                let Some(other) = layer_of(&module) else {
                    found.push(format!(
                        "src/{}:{}: `{module}` is in no layer",
                        rel.display(),
                        n + 1
                    ));
                    continue;
                };
                if other >= own {
                    let name = |l: usize| LAYERS.get(l).map_or("the binary", |l| l.0);
                    found.push(format!(
                        "src/{}:{}: `{top}` ({}) uses `{module}` ({}){}",
                        rel.display(),
                        n + 1,
                        name(own),
                        name(other),
                        if other == own {
                            ", a module of its own layer"
                        } else {
                            ", a layer above it"
                        }
                    ));
                }
            }
        }
    }
    found
}

#[test]
fn modules_import_only_from_layers_below() {
    let found = violations();
    assert!(
        found.is_empty(),
        "{} imports break the layering:\n{}",
        found.len(),
        found.join("\n")
    );
}

#[test]
fn the_scanner_sees_imports_and_ignores_comments_and_strings() {
    assert_eq!(
        named_modules(
            &code_of("use crate::render::Renderer; // crate::cli"),
            "crate::"
        ),
        ["render"]
    );
    assert_eq!(
        named_modules(
            &code_of("let s = \"crate::plan\"; f(crate::anim::x)"),
            "crate::"
        ),
        ["anim"]
    );
    assert!(named_modules(&code_of("$crate::volume::grid"), "crate::") == ["volume"]);
    assert!(named_modules("my_crate::plan", "crate::").is_empty());
    assert_eq!(layer_of("with_grid"), layer_of("volume"));
    assert!(layer_of("render") < layer_of("scene") && layer_of("scene") < layer_of("plan"));
}
