//! The folders of `follower/src/` show the tick's stages, and the math imports no I/O: nothing
//! in `model/`, `estimation/`, `compliance/` or `locomotion/` names a network, thread, process or
//! recording API, nor the process's edges (`process/`) or the MPC's thread (`mpc_worker.rs`).
//! Files are read only where a file is the input: the robot model's parser, and ConvexMPC's
//! replayable problem files.

use std::path::{Path, PathBuf};

/// The folders of the tick's math.
const MATH: [&str; 4] = ["model", "estimation", "compliance", "locomotion"];

/// What the math may not name (outside comments).
const FORBIDDEN: [&str; 12] = [
    "std::thread",
    "std::net",
    "std::process",
    "std::sync::mpsc",
    "std::env",
    "zenoh",
    "tokio",
    "mcap",
    "tandem_shared::transport",
    "crate::process",
    "crate::mpc_worker",
    "Instant::now",
];

/// File I/O, allowed only in the files whose input is a file.
const FILE_IO: [&str; 3] = ["std::fs", "std::io", "File::"];

/// The files that read or write files, and why.
const FILE_IO_ALLOWED: [(&str, &str); 3] = [
    ("model/mod.rs", "RobotModel::from_file reads an MJCF file"),
    ("model/mjcf.rs", "its parse error holds the reader's std::io::Error"),
    ("locomotion/mpc.rs", "ConvexMPC's problems are saved and loaded for replay"),
];

/// The violations in one file's text, as `path:line: what`.
fn violations(relative: &str, text: &str) -> Vec<String> {
    let file_io_allowed = FILE_IO_ALLOWED.iter().any(|(path, _)| *path == relative);
    let mut found = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let code = line.trim_start();
        if code.starts_with("//") {
            continue;
        }
        for name in FORBIDDEN {
            if code.contains(name) {
                found.push(format!("{relative}:{}: names {name}", n + 1));
            }
        }
        if !file_io_allowed {
            for name in FILE_IO {
                if code.contains(name) {
                    found.push(format!("{relative}:{}: file I/O ({name})", n + 1));
                }
            }
        }
    }
    found
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn the_math_imports_no_io() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    for folder in MATH {
        rust_files(&src.join(folder), &mut files);
    }
    assert!(files.len() >= 20, "the math folders hold the tick's modules: {files:?}");
    let mut found = Vec::new();
    for file in &files {
        let relative = file.strip_prefix(&src).unwrap().to_string_lossy().replace('\\', "/");
        let text = std::fs::read_to_string(file).unwrap();
        found.extend(violations(&relative, &text));
    }
    assert!(found.is_empty(), "the math names I/O:\n{}", found.join("\n"));
}

#[test]
fn each_stage_lives_in_its_folder() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    for (file, stage) in [
        ("estimation/mod.rs", "pub struct BaseEstimation"),
        ("compliance/mod.rs", "pub struct Compliance"),
        ("locomotion/gait_planning.rs", "pub struct GaitPlanning"),
        ("locomotion/whole_body.rs", "pub struct WholeBody"),
        ("locomotion/reactive_qp.rs", "pub struct FeedbackLaw"),
    ] {
        let text = std::fs::read_to_string(src.join(file)).unwrap();
        assert!(text.contains(stage), "{file} defines {stage}");
    }
}

#[test]
fn the_check_finds_what_it_looks_for() {
    let planted = "//! A module that says std::thread in its doc is fine.\n\
                   use std::thread::JoinHandle;\n\
                   fn f() { let _ = std::fs::read(\"x\"); }\n";
    let found = violations("estimation/wrench.rs", planted);
    assert_eq!(
        found,
        ["estimation/wrench.rs:2: names std::thread", "estimation/wrench.rs:3: file I/O (std::fs)"],
        "{found:?}"
    );
    let allowed = violations("model/mod.rs", planted);
    assert_eq!(allowed, ["model/mod.rs:2: names std::thread"], "file I/O allowed there");
}
