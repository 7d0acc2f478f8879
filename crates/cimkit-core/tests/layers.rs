//! The core's layers (src/lib.rs, docs/architecture.md): each module uses only the modules of
//! lower layers, and the two planners never each other. Read from the source, so a new `use`
//! that reaches the wrong way fails here.

use std::fs;
use std::path::Path;

/// Bottom to top; modules of one rank may not use each other either.
const LAYERS: &[(&str, u32)] = &[
    ("cpu", 0),
    ("error", 0),
    ("map", 1),
    ("driver", 2),
    ("rules", 3),
    ("scene", 4),
    ("predict", 5),
    ("edge", 6),
    ("sim", 7),
    ("metrics", 8),
    ("opt", 9),
    ("rl", 9),
    ("envs", 10),
];

fn rank(module: &str) -> Option<u32> {
    LAYERS.iter().find(|(m, _)| *m == module).map(|&(_, r)| r)
}

/// The top-level module of a source file under src/ ("map" for src/map/lane.rs).
fn module_of(path: &Path, src: &Path) -> String {
    let rel = path.strip_prefix(src).unwrap();
    let first = rel.components().next().unwrap().as_os_str().to_string_lossy().to_string();
    first.trim_end_matches(".rs").to_string()
}

fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Every `crate::X` a file names outside its tests.
fn used_modules(text: &str) -> Vec<String> {
    let code = text.split("#[cfg(test)]").next().unwrap();
    let mut out = Vec::new();
    for (k, _) in code.match_indices("crate::") {
        let rest = &code[k + "crate::".len()..];
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if !name.is_empty() && !out.contains(&name) {
            out.push(name);
        }
    }
    out
}

#[test]
fn no_module_uses_a_layer_above_it_and_the_planners_not_each_other() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut wrong = Vec::new();
    for f in &files {
        let module = module_of(f, &src);
        let Some(own) = rank(&module) else { continue }; // lib.rs
        for used in used_modules(&fs::read_to_string(f).unwrap()) {
            if used == module {
                continue;
            }
            let r = rank(&used).unwrap_or_else(|| panic!("{}: crate::{used} is in no layer", f.display()));
            if r >= own {
                wrong.push(format!("{} ({module}) uses crate::{used}", f.strip_prefix(&src).unwrap().display()));
            }
        }
    }
    assert!(wrong.is_empty(), "uses against the layers:\n{}", wrong.join("\n"));
    assert_eq!(files.iter().filter(|f| rank(&module_of(f, &src)).is_none()).count(), 1, "a module missing from LAYERS");
}
