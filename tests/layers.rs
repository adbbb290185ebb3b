//! The library's one-way layering and its silence, checked on the source: every module
//! uses only modules at or below its layer (the list of `src/lib.rs` and the README), and
//! only the command line (`src/cli/`, `src/main.rs`) writes to the terminal.

use std::path::{Path, PathBuf};

/// The layers, bottom first; a module may use its own layer and those below.
const LAYERS: [&[&str]; 12] = [
    &["real", "error", "axes", "progress"],
    &["model"],
    &["integrate"],
    &["simulate"],
    &["gpu"],
    &["backend"],
    &["ensemble"],
    &["io"],
    &["durable"],
    &["throughput"],
    &["experiment"],
    &["config"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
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

/// The library's source files with their top module (`src/gpu/engine.rs` -> `gpu`).
fn library_files() -> Vec<(String, PathBuf)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files
        .into_iter()
        .filter_map(|p| {
            let rel = p.strip_prefix(&src).unwrap();
            let top = rel.components().next()?.as_os_str().to_str()?.trim_end_matches(".rs").to_string();
            (top != "cli" && top != "main" && top != "lib").then_some((top, p))
        })
        .collect()
}

/// Modules named as `crate::NAME` in `text`, outside comments.
fn crate_uses(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let mut rest = line.split("//").next().unwrap();
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            out.push(name);
        }
    }
    out
}

#[test]
fn every_module_uses_only_modules_at_or_below_its_layer() {
    let mut violations = Vec::new();
    for (module, path) in library_files() {
        let own = layer_of(&module).unwrap_or_else(|| panic!("{module} ({}) is in no layer", path.display()));
        let text = std::fs::read_to_string(&path).unwrap();
        for used in crate_uses(&text) {
            // `crate::Error`, `crate::with_real!` and the like are re-exports of the lowest layer.
            let Some(layer) = layer_of(&used) else { continue };
            if layer > own {
                violations.push(format!("{} ({module}) uses {used}", path.display()));
            }
        }
    }
    assert!(violations.is_empty(), "uses of higher layers:\n{}", violations.join("\n"));
}

#[test]
fn the_library_never_prints() {
    let mut printing = Vec::new();
    for (_, path) in library_files() {
        let text = std::fs::read_to_string(&path).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap();
            if ["println!", "eprintln!", "print!(", "eprint!(", "dbg!("].iter().any(|m| code.contains(m)) {
                printing.push(format!("{}:{}: {}", path.display(), n + 1, line.trim()));
            }
        }
    }
    assert!(printing.is_empty(), "the library prints (log or return instead):\n{}", printing.join("\n"));
}

#[test]
fn the_layer_check_sees_a_use_of_a_higher_layer() {
    assert_eq!(crate_uses("use crate::experiment::sweep::Sweep; // crate::cli"), ["experiment"]);
    assert_eq!(crate_uses("// use crate::config;"), Vec::<String>::new());
    assert!(layer_of("config") > layer_of("experiment"));
}

/// The rust code block under `## Using the library` in the README.
fn readme_example() -> String {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let section = &readme[readme.find("## Using the library").expect("README has the library section")..];
    let start = section.find("```rust\n").expect("the section has a rust block") + "```rust\n".len();
    section[start..start + section[start..].find("```").unwrap()].to_string()
}

#[test]
fn the_readme_library_example_is_the_crate_front_page_example() {
    let lib = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs")).unwrap();
    let doc: Vec<&str> = lib
        .lines()
        .take_while(|l| l.starts_with("//!"))
        .map(|l| l.trim_start_matches("//!").trim_start())
        .collect();
    let open = doc.iter().position(|l| *l == "```").expect("the front page has an example");
    let close = open + 1 + doc[open + 1..].iter().position(|l| *l == "```").unwrap();
    let front: String = doc[open + 1..close].iter().map(|l| format!("{l}\n")).collect();
    let strip = |s: &str| s.lines().map(str::trim).collect::<Vec<_>>().join("\n");
    assert_eq!(strip(&readme_example()), strip(&front), "README's library example and the crate docs differ");
}
