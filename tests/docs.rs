//! The repository stands on its own: no file cites the reference documents kept outside it (the
//! team's design, ecosystem, style and Go2 notes), and every command `docs/decisions.md` names
//! exists: each bench is declared in its crate's `Cargo.toml`, each test file is there, and each
//! scenario file is in `scenarios/cases/`.
//!
//! A path up into a `shared` folder is outside the repository unless, read from the mentioning
//! file's folder, it names a file inside the repository (as the `#[path]` attributes that share
//! `shared/tests/common/loopback.rs` do).

use std::path::{Component, Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

// The names looked for are spelled in pieces, so that this file is scanned like every other
// and does not match itself.
const ECOSYSTEM: &str = concat!("ecosystem", ".md");
const DESIGN: &str = concat!("design", ".md");
const STYLE: &str = concat!("style", ".md");
/// The folder beside the repository that holds the reference documents.
const OUTSIDE_FOLDER: &str = concat!("..", "/shared");

/// Names of the outside documents, matched case-insensitively anywhere in a line.
const OUTSIDE_NAMES: [&str; 4] =
    [ECOSYSTEM, concat!("go2", "-facts"), concat!("go2", "-protocol"), STYLE];

/// The files git knows of in the repository, relative to `root`: tracked ones and new ones that
/// are not ignored.
fn repository_files(root: &Path) -> Vec<String> {
    let output = Command::new("git")
        .args(["ls-files", "--cached", "--others", "--exclude-standard", "-z"])
        .current_dir(root)
        .output()
        .expect("git runs");
    assert!(output.status.success(), "git ls-files: {}", String::from_utf8_lossy(&output.stderr));
    String::from_utf8(output.stdout)
        .expect("file names are UTF-8")
        .split('\0')
        .filter(|name| !name.is_empty())
        .map(str::to_string)
        .collect()
}

/// Whether `path`, read from the folder of `file` (both relative to `root`), names something
/// that exists inside the repository.
fn resolves_inside(root: &Path, file: &Path, path: &str) -> bool {
    let mut parts: Vec<PathBuf> = file
        .parent()
        .map(|dir| {
            dir.components()
                .filter_map(|c| match c {
                    Component::Normal(p) => Some(PathBuf::from(p)),
                    _ => None,
                })
                .collect()
        })
        .unwrap_or_default();
    for component in Path::new(path).components() {
        match component {
            Component::ParentDir => {
                if parts.pop().is_none() {
                    return false;
                }
            }
            Component::CurDir => {}
            Component::Normal(p) => parts.push(PathBuf::from(p)),
            Component::RootDir | Component::Prefix(_) => return false,
        }
    }
    let inside: PathBuf = parts.iter().collect();
    !inside.as_os_str().is_empty() && root.join(inside).exists()
}

/// Byte offsets of every occurrence of `needle` in `haystack`.
fn occurrences<'a>(haystack: &'a str, needle: &'a str) -> impl Iterator<Item = usize> + 'a {
    haystack.match_indices(needle).map(|(i, _)| i)
}

fn is_path_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.' | b'/')
}

/// Every citation of an outside document in `text`, the contents of `file` (relative to
/// `root`), as `file:line: what, in: the line`.
fn forbidden_citations(file: &Path, text: &str, root: &Path) -> Vec<String> {
    let mut found = Vec::new();
    for (index, line) in text.lines().enumerate() {
        // ASCII lowercase keeps every byte offset where it was.
        let lower = line.to_ascii_lowercase();
        let bytes = lower.as_bytes();
        let mut what: Vec<String> = OUTSIDE_NAMES
            .iter()
            .filter(|name| lower.contains(*name))
            .map(|name| format!("`{name}`"))
            .collect();
        if occurrences(&lower, DESIGN).any(|i| i < 5 || &bytes[i - 5..i] != b"docs/") {
            what.push(format!("`{DESIGN}` (not `docs/…`)"));
        }
        for i in occurrences(&lower, OUTSIDE_FOLDER) {
            let mut start = i;
            while start > 0 && matches!(bytes[start - 1], b'.' | b'/') {
                start -= 1;
            }
            let mut end = i;
            while end < bytes.len() && is_path_byte(bytes[end]) {
                end += 1;
            }
            let path = &line[start..end];
            if !resolves_inside(root, file, path) {
                what.push(format!("`{path}` (outside the repository)"));
            }
        }
        if !what.is_empty() {
            found.push(format!(
                "{}:{}: {}, in: {}",
                file.display(),
                index + 1,
                what.join(", "),
                line.trim()
            ));
        }
    }
    found
}

/// The folder of a workspace crate.
fn crate_folder(krate: &str) -> Option<&'static str> {
    match krate {
        "tandem-shared" => Some("shared"),
        "tandem-follower" => Some("follower"),
        "tandem-leader" => Some("leader"),
        "tandem-scenarios" => Some("scenarios"),
        "tandem-tests" => Some("tests"),
        _ => None,
    }
}

/// The value after `flag` among `tokens`.
fn flag_value<'a>(tokens: &[&'a str], flag: &str) -> Option<&'a str> {
    tokens.iter().position(|t| *t == flag).and_then(|i| tokens.get(i + 1).copied())
}

fn manifest(root: &Path, folder: &str) -> Result<toml::Table, String> {
    let path = root.join(folder).join("Cargo.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.parse().map_err(|e| format!("{}: {e}", path.display()))
}

/// The `[[bench]]` or `[[test]]` table named `name` in a manifest, if any.
fn target<'a>(manifest: &'a toml::Table, kind: &str, name: &str) -> Option<&'a toml::Table> {
    manifest
        .get(kind)?
        .as_array()?
        .iter()
        .filter_map(|t| t.as_table())
        .find(|t| t.get("name").and_then(|n| n.as_str()) == Some(name))
}

/// What is wrong with one `cargo bench` or `cargo test` command (its whitespace-separated
/// words), if anything.
fn command_problem(root: &Path, tokens: &[&str]) -> Option<String> {
    let command = tokens.join(" ");
    let Some(krate) = flag_value(tokens, "-p") else {
        return Some(format!("`{command}` names no crate (-p)"));
    };
    let Some(folder) = crate_folder(krate) else {
        return Some(format!("`{command}`: no workspace crate is called {krate}"));
    };
    let manifest = match manifest(root, folder) {
        Ok(m) => m,
        Err(e) => return Some(format!("`{command}`: {e}")),
    };
    match tokens[1] {
        "bench" => {
            let Some(bench) = flag_value(tokens, "--bench") else {
                return Some(format!("`{command}` names no bench (--bench)"));
            };
            if target(&manifest, "bench", bench).is_none() {
                return Some(format!("`{command}`: {folder}/Cargo.toml declares no bench {bench}"));
            }
        }
        _ => {
            if tokens.contains(&"--lib") {
                if !root.join(folder).join("src/lib.rs").is_file() {
                    return Some(format!("`{command}`: {folder} has no library"));
                }
                return None;
            }
            let Some(test) = flag_value(tokens, "--test") else {
                return Some(format!("`{command}` names no test file (--test or --lib)"));
            };
            let tests = root.join(folder).join("tests");
            let declared = target(&manifest, "test", test).map(|t| {
                let path = t.get("path").and_then(|p| p.as_str());
                path.map_or(tests.join(format!("{test}.rs")), |p| root.join(folder).join(p))
            });
            let exists = declared.is_some_and(|p| p.is_file())
                || tests.join(format!("{test}.rs")).is_file()
                || tests.join(test).join("main.rs").is_file();
            if !exists {
                return Some(format!("`{command}`: {folder} has no test {test}"));
            }
        }
    }
    None
}

/// Checks every bench, test and scenario file that `text` (the decisions) names. Returns how many
/// names it checked and what is wrong.
fn decision_problems(text: &str, root: &Path) -> (usize, Vec<String>) {
    let mut checked = 0;
    let mut problems = Vec::new();
    // Odd pieces between backticks are code spans; a span may run over a line break.
    for span in text.split('`').skip(1).step_by(2) {
        let tokens: Vec<&str> = span.split_whitespace().collect();
        if tokens.len() >= 2 && tokens[0] == "cargo" && matches!(tokens[1], "bench" | "test") {
            checked += 1;
            problems.extend(command_problem(root, &tokens));
        }
    }
    for i in occurrences(text, "scenarios/cases/") {
        let rest = &text.as_bytes()[i..];
        let len = rest.iter().take_while(|b| is_path_byte(**b)).count();
        let path = text[i..i + len].trim_end_matches('.');
        checked += 1;
        if !path.ends_with(".toml") {
            problems.push(format!("`{path}` is not a scenario file (*.toml)"));
        } else if !root.join(path).is_file() {
            problems.push(format!("`{path}` does not exist"));
        }
    }
    (checked, problems)
}

#[test]
fn no_file_cites_the_reference_documents_outside_the_repository() {
    let root = root();
    let files = repository_files(&root);
    assert!(files.iter().any(|f| f == "README.md"), "git lists the repository's files");
    let mut found = Vec::new();
    for file in &files {
        // Deleted but still tracked, or not text: nothing to read.
        let Ok(bytes) = std::fs::read(root.join(file)) else { continue };
        let Ok(text) = String::from_utf8(bytes) else { continue };
        found.extend(forbidden_citations(Path::new(file), &text, &root));
    }
    assert!(
        found.is_empty(),
        "cite docs/conventions.md or docs/decisions.md instead:\n{}",
        found.join("\n")
    );
}

#[test]
fn every_command_the_decisions_name_exists() {
    let root = root();
    let text = std::fs::read_to_string(root.join("docs/decisions.md")).expect("docs/decisions.md");
    let (checked, problems) = decision_problems(&text, &root);
    assert!(checked > 0, "docs/decisions.md names no bench, test or scenario");
    assert!(problems.is_empty(), "docs/decisions.md:\n{}", problems.join("\n"));
}

#[test]
fn the_checks_report_what_they_are_for() {
    let root = root();
    let file = Path::new("follower/src/mpc.rs");

    let capitalised = format!("D{}", &DESIGN[1..]);
    let cited = format!(
        "//! ok\n/// Weights as {ECOSYSTEM} says (see {OUTSIDE_FOLDER}/docs/{DESIGN}, {capitalised} §2).\n"
    );
    let found = forbidden_citations(file, &cited, &root);
    assert_eq!(found.len(), 1, "{found:?}");
    let report = &found[0];
    assert!(report.starts_with("follower/src/mpc.rs:2: "), "{report}");
    for what in [
        format!("`{ECOSYSTEM}`"),
        format!("`{DESIGN}` (not"),
        format!("`{OUTSIDE_FOLDER}/docs/{DESIGN}` (outside"),
    ] {
        assert!(report.contains(&what), "{what} in {report}");
    }
    for line in [
        format!("// {} §3a", OUTSIDE_NAMES[1]),
        format!("// {}.md", OUTSIDE_NAMES[2].to_ascii_uppercase()),
        format!("// {STYLE}"),
        format!("# ../{OUTSIDE_FOLDER}/x"),
    ] {
        assert_eq!(forbidden_citations(file, &line, &root).len(), 1, "{line}");
    }
    // Inside the repository: a shared test helper, and the project's own docs.
    let fine = format!(
        "#[path = \"../{OUTSIDE_FOLDER}/tests/common/loopback.rs\"]\n\
         // docs/conventions.md, Frames; docs/decisions.md; docs/{DESIGN}\n"
    );
    assert!(forbidden_citations(Path::new("follower/tests/cli.rs"), &fine, &root).is_empty());
    let helper = format!("#[path = \"{OUTSIDE_FOLDER}/tests/common/loopback.rs\"]");
    assert!(forbidden_citations(Path::new("tests/red_team.rs"), &helper, &root).is_empty());
    assert_eq!(forbidden_citations(Path::new("README.md"), &helper, &root).len(), 1);

    let decisions = "- **Measured by:** `cargo bench -p tandem-follower --bench mpc`, \
        `cargo bench -p tandem-follower --bench no_such_bench`, `cargo test -p\n  \
        tandem-follower --test mpc solves`, `cargo test -p tandem-follower --test no_such_test`, \
        `cargo test -p tandem-tests --test docs`, `cargo bench -p tandem-nothing --bench mpc`, \
        `cargo test -p tandem-scenarios --lib pendulum`, `cargo bench -p tandem-shared`, \
        `cargo run --release -p tandem-scenarios -- run scenarios/cases/stand.toml --out x`, \
        `scenarios/cases/no-such-case.toml`.";
    let (checked, problems) = decision_problems(decisions, &root);
    assert_eq!(checked, 10, "{problems:#?}");
    assert_eq!(problems.len(), 5, "{problems:#?}");
    for what in
        ["no_such_bench", "no_such_test", "tandem-nothing", "names no bench", "no-such-case"]
    {
        assert!(problems.iter().any(|p| p.contains(what)), "{what}: {problems:#?}");
    }
}
