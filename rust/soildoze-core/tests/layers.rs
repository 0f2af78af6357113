//! The crate's layers (`src/lib.rs`, `docs/design.md`): each top-level module may name
//! (`crate::<module>`) only the modules of the layers below it, so the modules form no
//! cycle and the picture in the docs is the code's.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Bottom first; modules in one layer may not name each other unless listed as below.
const LAYERS: &[&[&str]] = &[
    // The errors first: reading an asset file can fail (`assets::read_file`).
    &["error"],
    &["rng", "assets", "info"],
    &["config"],
    &["soil"],
    &["terrain"],
    &["tool"],
    // Particles sit beside the tool: they collide with the blade and give it a surcharge
    // through `tool::Surcharge`; the tool never names them.
    &["particles"],
    &["world"],
    &["vehicle"],
    &["env"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable src") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The modules a file names as `crate::<name>`.
fn named_modules(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in text.match_indices("crate::") {
        // `soildoze_crate::` or similar identifiers ending in "crate" are not paths.
        if i > 0 && (text.as_bytes()[i - 1].is_ascii_alphanumeric() || text.as_bytes()[i - 1] == b'_') {
            continue;
        }
        let rest = &text[i + "crate::".len()..];
        let name: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
        if name.chars().next().is_some_and(|c| c.is_ascii_lowercase()) {
            out.insert(name);
        }
    }
    out
}

#[test]
fn every_module_names_only_the_layers_below_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut violations = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).expect("under src");
        let top = rel.components().next().expect("a component").as_os_str().to_string_lossy();
        let top = top.trim_end_matches(".rs").to_owned();
        if top == "lib" {
            continue;
        }
        let own = layer_of(&top).unwrap_or_else(|| panic!("module {top} is in no layer of LAYERS"));
        let text = std::fs::read_to_string(file).expect("readable file");
        for m in named_modules(&text) {
            if m == top {
                continue;
            }
            match layer_of(&m) {
                Some(l) if l < own => {}
                Some(_) => violations.push(format!("{} names crate::{m}", rel.display())),
                None => violations.push(format!("{} names crate::{m}, which is in no layer", rel.display())),
            }
        }
    }
    assert!(violations.is_empty(), "layer violations:\n{}", violations.join("\n"));
}

#[test]
fn the_check_sees_a_violation() {
    // The parser finds the names a file uses, so the test above can fail.
    let names = named_modules("use crate::world::SoilWorld;\nlet x = soildoze_crate::y; crate::env::task");
    assert_eq!(names, BTreeSet::from(["env".to_owned(), "world".to_owned()]));
}
