//! Every file the documentation names exists: README.md, ARCHITECTURE.md and every `*.md`
//! under `docs/` are read, the repository paths they name are taken out, and each must be in
//! the tree. A doc that names a moved or deleted file fails here, with every such reference
//! listed as `file:line`.
//!
//! What counts as a reference, and when it must exist:
//!
//! - **Markdown links** `[text](target)` to a local target (not `scheme://…`, not `mailto:`,
//!   not an anchor alone): resolved from the linking file's directory, as a Markdown viewer
//!   does, and always checked. The `#fragment` is dropped.
//! - **Words of code**: every whitespace-separated word of an inline code span (`` `…` ``) and
//!   of a fenced code block, so that `scripts/soak.sh [SECONDS]` and a command line naming
//!   `--config docs/rigs/lab-axis.toml` are both seen. A word is stripped of the quotes,
//!   brackets and punctuation around it, of what precedes its last `=`, and of a leading `./`.
//!   It is a repository path when it looks like a path (it contains `/`, or ends in one of
//!   [`EXTENSIONS`]) and its first component is a top-level entry of the repository: a file or
//!   directory at its root other than `.git` and what the root `.gitignore` names (`target/`,
//!   `runs/`). Such a path is relative to the repository root and must exist, whole.
//! - Not paths, never checked: a word with `://` (a URL, `udp://…`, `ethercat://…`); one that
//!   starts with `/`, `~` or `-` (`/dev/shm/…`, `~/.cache/…`, flags); one holding a
//!   placeholder, a variable or a glob (any of [`NOT_A_PATH`]: `hil/<loop>/<stream>`,
//!   `$TMPDIR/hil-<uid>/`, `/dev/shm/hil<uid>_*`); and every word whose first component is not
//!   a top-level entry: run outputs (`run.mcap`, `runs/…`, `report/`), entity paths
//!   (`sensor/position_m`), files of other repositories (`event/common.rs`).
//! - **Rust files named alone**: a word ending in `.rs` without a `/` (`up.rs`, as
//!   ARCHITECTURE.md names a crate's modules) must be the name of some `.rs` file in the tree
//!   (outside `.git` and what `.gitignore` names). Weaker than a path, it still catches a module
//!   that was renamed or removed.
//!
//! So `tests/data/emps/` and `plant-proc/src/main.rs` are checked, and so would be a wrong
//! `tests/data/nonexistent.csv` or `plant-proc/src/nothing.rs`; a typo in the first component
//! itself (`plant-prc/…`) is not, because it is not a top-level entry.
//!
//! Standard library only. Built by cargo, the repository is `CARGO_MANIFEST_DIR/..`; built by
//! plain `rustc --test` and run from the repository root, it is the current directory.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

/// Endings that make a word without a `/` look like a file name.
const EXTENSIONS: [&str; 10] = [
    ".rs", ".md", ".toml", ".sh", ".py", ".csv", ".txt", ".json", ".yml", ".lock",
];

/// Characters that mark a placeholder, a glob or an elision: such a word is not one path.
const NOT_A_PATH: [char; 10] = ['<', '>', '*', '?', '{', '}', '…', '|', '\\', '$'];

/// What must exist for a reference to hold.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Target {
    /// This path, relative to the repository root.
    Path(String),
    /// Some `.rs` file of the tree with this name.
    RustFile(String),
}

/// One path-like reference of a document.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Reference {
    /// 1-based line of the document where the reference starts.
    line: usize,
    target: Target,
    /// The reference as written (for the failure message).
    written: String,
}

/// What a tree holds that references may name.
struct Tree {
    root: PathBuf,
    /// Names at the root that a path may start with.
    top_level: BTreeSet<String>,
    /// Names of every `.rs` file in the tree.
    rust_files: BTreeSet<String>,
}

impl Tree {
    fn read(root: &Path) -> Tree {
        let ignored = ignored_names(root);
        let top_level = fs::read_dir(root)
            .expect("the repository root")
            .filter_map(|entry| entry.ok())
            .map(|entry| entry.file_name().to_string_lossy().into_owned())
            .filter(|name| !ignored.contains(name))
            .collect();
        let mut rust_files = BTreeSet::new();
        collect_rust_files(root, &ignored, &mut rust_files);
        Tree {
            root: root.to_path_buf(),
            top_level,
            rust_files,
        }
    }

    fn holds(&self, target: &Target) -> bool {
        match target {
            Target::Path(path) => self.root.join(path).exists(),
            Target::RustFile(name) => self.rust_files.contains(name),
        }
    }
}

fn repo_root() -> PathBuf {
    match option_env!("CARGO_MANIFEST_DIR") {
        Some(dir) => Path::new(dir).join(".."),
        None => std::env::current_dir()
            .expect("the current directory")
            .join("tests")
            .join(".."),
    }
}

/// `.git` and the plain names of the root `.gitignore` (`target/`, `runs/`): not the tree's.
fn ignored_names(root: &Path) -> BTreeSet<String> {
    let mut ignored: BTreeSet<String> = BTreeSet::from([".git".to_string()]);
    if let Ok(gitignore) = fs::read_to_string(root.join(".gitignore")) {
        for line in gitignore.lines() {
            let entry = line.trim().trim_start_matches('/').trim_end_matches('/');
            if !entry.is_empty()
                && !entry.starts_with('#')
                && !entry.contains(['*', '?', '[', '!', '/'])
            {
                ignored.insert(entry.to_string());
            }
        }
    }
    ignored
}

fn collect_rust_files(dir: &Path, ignored: &BTreeSet<String>, out: &mut BTreeSet<String>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.filter_map(|entry| entry.ok()) {
        let name = entry.file_name().to_string_lossy().into_owned();
        if ignored.contains(&name) {
            continue;
        }
        let path = entry.path();
        if path.is_dir() {
            collect_rust_files(&path, ignored, out);
        } else if name.ends_with(".rs") {
            out.insert(name);
        }
    }
}

/// The documents checked, relative to the root: README.md, ARCHITECTURE.md, docs/**/*.md.
fn documents(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, root: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = fs::read_dir(dir) else {
            return;
        };
        for entry in entries.filter_map(|entry| entry.ok()) {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, root, out);
            } else if path.extension().is_some_and(|ext| ext == "md") {
                out.push(path.strip_prefix(root).unwrap_or(&path).to_path_buf());
            }
        }
    }
    let mut docs: Vec<PathBuf> = ["README.md", "ARCHITECTURE.md"]
        .iter()
        .map(PathBuf::from)
        .filter(|doc| root.join(doc).is_file())
        .collect();
    let mut under_docs = Vec::new();
    walk(&root.join("docs"), root, &mut under_docs);
    under_docs.sort();
    docs.extend(under_docs);
    docs
}

/// What a word of code names in the repository, or `None` when the rule says nothing.
fn target_of_word(word: &str, top_level: &BTreeSet<String>) -> Option<Target> {
    let trim = |c: char| "\"'`()[],;:".contains(c);
    let mut word = word.trim_matches(trim);
    if let Some((_, value)) = word.rsplit_once('=') {
        word = value.trim_matches(trim);
    }
    // A sentence's full stop after a span's last word, not a `..` component.
    if !word.ends_with("..") {
        word = word.strip_suffix('.').unwrap_or(word);
    }
    let word = word.strip_prefix("./").unwrap_or(word);
    if word.is_empty()
        || word.contains("://")
        || word.starts_with(['/', '~', '-'])
        || word.contains(NOT_A_PATH)
    {
        return None;
    }
    let looks_like_a_path = word.contains('/') || EXTENSIONS.iter().any(|ext| word.ends_with(ext));
    let first = word.split('/').next().unwrap_or("");
    if looks_like_a_path && top_level.contains(first) {
        Some(Target::Path(word.to_string()))
    } else if !word.contains('/') && word.len() > ".rs".len() && word.ends_with(".rs") {
        Some(Target::RustFile(word.to_string()))
    } else {
        None
    }
}

/// A Markdown link's target as a path relative to the root, or `None` for a URL or an anchor.
fn repo_path_of_link(target: &str, document: &Path) -> Option<String> {
    let target = target.trim().trim_start_matches('<');
    let target = target.split_whitespace().next().unwrap_or("");
    let target = target.trim_end_matches('>');
    let target = target.split('#').next().unwrap_or("");
    if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
        return None;
    }
    if let Some(from_root) = target.strip_prefix('/') {
        return Some(from_root.to_string());
    }
    let dir = document.parent().unwrap_or(Path::new(""));
    Some(dir.join(target).to_string_lossy().into_owned())
}

/// Whether `line` opens or closes a fenced code block.
fn is_fence(line: &str) -> bool {
    let line = line.trim_start();
    line.starts_with("```") || line.starts_with("~~~")
}

/// Every repository path `text` (the contents of `document`) names, by the rule above.
fn references(text: &str, document: &Path, top_level: &BTreeSet<String>) -> Vec<Reference> {
    let mut found = Vec::new();
    let mut words_of = |line: usize, code: &str, found: &mut Vec<Reference>| {
        for word in code.split_whitespace() {
            if let Some(target) = target_of_word(word, top_level) {
                found.push(Reference {
                    line,
                    target,
                    written: word.to_string(),
                });
            }
        }
    };
    // Prose between fences is scanned as one piece, since a code span may break across lines.
    let mut prose = String::new();
    let mut prose_start = 1;
    let mut in_fence = false;
    let lines: Vec<&str> = text.lines().collect();
    for (index, line) in lines.iter().enumerate() {
        let number = index + 1;
        if is_fence(line) {
            if !in_fence {
                scan_prose(&prose, prose_start, document, &mut found, &mut words_of);
                prose.clear();
            }
            in_fence = !in_fence;
            prose_start = number + 1;
            continue;
        }
        if in_fence {
            words_of(number, line, &mut found);
        } else {
            prose.push_str(line);
            prose.push('\n');
        }
    }
    scan_prose(&prose, prose_start, document, &mut found, &mut words_of);
    found.sort_by_key(|reference| reference.line);
    found
}

/// The code spans and link targets of `prose`, whose first line is line `start`.
fn scan_prose(
    prose: &str,
    start: usize,
    document: &Path,
    found: &mut Vec<Reference>,
    words_of: &mut impl FnMut(usize, &str, &mut Vec<Reference>),
) {
    let bytes = prose.as_bytes();
    let line_at = |offset: usize| start + prose[..offset].matches('\n').count();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'`' {
            let run = bytes[i..].iter().take_while(|&&b| b == b'`').count();
            let fence = &prose[i..i + run];
            // The span closes at the next run of exactly as many backticks.
            let mut j = i + run;
            let mut close = None;
            while let Some(at) = prose[j..].find(fence) {
                let at = j + at;
                let end = at + run;
                let longer = bytes.get(end) == Some(&b'`');
                if !longer {
                    close = Some(at);
                    break;
                }
                j = end + bytes[end..].iter().take_while(|&&b| b == b'`').count();
            }
            match close {
                Some(at) => {
                    words_of(line_at(i), &prose[i + run..at], found);
                    i = at + run;
                }
                None => i += run,
            }
        } else if prose[i..].starts_with("](") {
            let target_start = i + 2;
            let Some(len) = prose[target_start..].find(')') else {
                break;
            };
            let target = &prose[target_start..target_start + len];
            if let Some(path) = repo_path_of_link(target, document) {
                found.push(Reference {
                    line: line_at(i),
                    target: Target::Path(path),
                    written: target.to_string(),
                });
            }
            i = target_start + len + 1;
        } else {
            i += prose[i..].chars().next().map_or(1, char::len_utf8);
        }
    }
}

/// `file:line: reference` for every reference of `text` that `tree` does not hold.
fn missing_paths(tree: &Tree, document: &Path, text: &str) -> Vec<String> {
    references(text, document, &tree.top_level)
        .into_iter()
        .filter(|reference| !tree.holds(&reference.target))
        .map(|reference| {
            let meaning = match &reference.target {
                Target::Path(path) if *path == reference.written => String::new(),
                Target::Path(path) => format!(" ({path})"),
                Target::RustFile(_) => " (no .rs file of that name)".to_string(),
            };
            format!(
                "{}:{}: `{}`{meaning}",
                document.display(),
                reference.line,
                reference.written
            )
        })
        .collect()
}

#[test]
fn every_path_the_docs_name_exists() {
    let root = repo_root();
    let tree = Tree::read(&root);
    let docs = documents(&root);
    assert!(
        docs.iter().any(|doc| doc == Path::new("README.md")),
        "README.md not found under {}",
        root.display()
    );
    let mut missing = Vec::new();
    let mut checked = 0;
    for doc in &docs {
        let text = fs::read_to_string(root.join(doc)).expect("a readable document");
        checked += references(&text, doc, &tree.top_level).len();
        missing.extend(missing_paths(&tree, doc, &text));
    }
    println!(
        "{checked} repository paths named in {} documents, {} missing",
        docs.len(),
        missing.len()
    );
    assert!(
        missing.is_empty(),
        "{} paths named in the docs do not exist:\n{}",
        missing.len(),
        missing.join("\n")
    );
}

#[test]
fn the_rule_takes_repository_paths_and_leaves_the_rest() {
    let top_level: BTreeSet<String> =
        ["tests", "plant-proc", "docs", "scripts", "hil", "README.md"]
            .iter()
            .map(|name| name.to_string())
            .collect();
    let text = "\
Data in `tests/data/emps/`, a model in `plant-proc/src/nothing.rs`, see the [protocol](drive-link.md).
Not paths: `run.mcap`, `runs/<time>/run.mcap`, `hil/<loop>/<stream>`, `~/.cache/hil-target`,
`/dev/shm/hil0_*`, `udp://127.0.0.1:7700`, `sensor/position_m`, `--out`, [a site](https://example.org),
[here](#anchor). A span across lines: `scripts/soak.sh
[SECONDS]`, `README.md` and the supervisor (`up.rs`).

```sh
./scripts/install.sh && hil up --config=tests/data/nonexistent.csv   # `not/a/span`
file = \"docs/rigs/lab-axis.toml\"
```
";
    let found: Vec<(usize, Target)> = references(text, Path::new("docs/example.md"), &top_level)
        .into_iter()
        .map(|reference| (reference.line, reference.target))
        .collect();
    let path = |line: usize, path: &str| (line, Target::Path(path.to_string()));
    let expected = vec![
        path(1, "tests/data/emps/"),
        path(1, "plant-proc/src/nothing.rs"),
        path(1, "docs/drive-link.md"),
        path(4, "scripts/soak.sh"),
        path(5, "README.md"),
        (5, Target::RustFile("up.rs".to_string())),
        path(8, "scripts/install.sh"),
        path(8, "tests/data/nonexistent.csv"),
        path(9, "docs/rigs/lab-axis.toml"),
    ];
    assert_eq!(found, expected);
}

#[test]
fn a_wrong_path_is_reported_with_its_line_and_a_right_one_is_not() {
    let tree = Tree::read(&repo_root());
    let text = "The data: `tests/data/emps/emps_train.csv`.\n\
                The model: `plant-proc/src/nothing.rs`; the table: `tests/data/nonexistent.csv`.\n\
                The plant: `plant-proc/src/main.rs`; the protocol: [link](drive-link.md), [gone](gone.md).\n\
                The supervisor (`up.rs`) and a module that never was (`nothing_here.rs`).\n";
    let missing = missing_paths(&tree, Path::new("docs/example.md"), text);
    assert_eq!(
        missing,
        [
            "docs/example.md:2: `plant-proc/src/nothing.rs`",
            "docs/example.md:2: `tests/data/nonexistent.csv`",
            "docs/example.md:3: `gone.md` (docs/gone.md)",
            "docs/example.md:4: `nothing_here.rs` (no .rs file of that name)",
        ]
    );
}
