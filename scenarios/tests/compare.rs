//! `tandem-scenarios compare`: runs that behave the same pass, a flipped outcome or a metric
//! moved past its tolerance fails and is named, a run on one side only fails, and unreadable
//! folders are bad input (exit 2) naming the file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn compare(args: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem-scenarios"))
        .arg("compare")
        .args(args)
        .output()
        .expect("runs")
}

fn folder(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("tandem-compare-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write_run(dir: &Path, scenario: &str, passed: bool, tracking: f64) {
    let run = dir.join(scenario);
    std::fs::create_dir_all(&run).unwrap();
    let summary = serde_json::json!({
        "scenario": scenario, "scenario_file": format!("{scenario}.toml"), "backend": "rapier",
        "seed": 1, "dt_s": 0.001, "sim_time_s": 5.0, "wall_time_s": 0.5,
        "real_time_factor": 10.0, "fell": false, "passed": passed,
        "metrics": { "tracking_rms_mps": tracking, "min_base_height_m": 0.25, "unset": null },
        "criteria": [], "digest": "0",
    });
    std::fs::write(run.join("summary.json"), summary.to_string()).unwrap();
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn the_same_behaviour_passes_and_a_change_is_named() {
    let before = folder("before");
    write_run(&before, "walk", true, 0.10);
    write_run(&before, "turn", true, 0.20);
    let same = folder("same");
    write_run(&same, "walk", true, 0.1019);
    write_run(&same, "turn", true, 0.20);
    let out = compare(&[&before, &same]);
    assert_eq!(out.status.code(), Some(0), "{}", stdout(&out));
    assert!(stdout(&out).contains("| walk (rapier) | true → true |"), "{}", stdout(&out));

    let moved = folder("moved");
    write_run(&moved, "walk", true, 0.103);
    write_run(&moved, "turn", true, 0.20);
    let out = compare(&[&before, &moved]);
    assert_eq!(out.status.code(), Some(1));
    let text = stdout(&out);
    assert!(
        text.contains("| walk (rapier) | tracking_rms_mps | 0.100000 | 0.103000 | DIFFERS |"),
        "{text}"
    );
    assert!(!text.contains("| turn (rapier) | tracking_rms_mps"), "only what differs: {text}");

    let flipped = folder("flipped");
    write_run(&flipped, "walk", false, 0.10);
    write_run(&flipped, "turn", true, 0.20);
    assert_eq!(compare(&[&before, &flipped]).status.code(), Some(1), "passed flipped");

    let missing = folder("missing");
    write_run(&missing, "walk", true, 0.10);
    let out = compare(&[&before, &missing]);
    assert_eq!(out.status.code(), Some(1), "a run only before");
    assert!(stdout(&out).contains("→ absent"), "{}", stdout(&out));
}

#[test]
fn unreadable_folders_are_bad_input_naming_the_file() {
    let before = folder("good");
    write_run(&before, "walk", true, 0.10);
    let broken = folder("broken");
    std::fs::create_dir_all(broken.join("walk")).unwrap();
    std::fs::write(broken.join("walk/summary.json"), "{ not json").unwrap();
    let out = compare(&[&before, &broken]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("walk/summary.json"), "{err}");

    let empty = folder("empty");
    let out = compare(&[&before, &empty]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no run in it"));
    let out = compare(&[&before, &empty.join("nowhere")]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot list"));
}

/// `compare FILE.toml…` runs each scenario on both backends; a binary built without MuJoCo says
/// so and exits 3, an unreadable scenario is bad input (exit 2) naming the file, and neither a
/// folder pair nor files is refused.
#[test]
#[cfg(not(feature = "mujoco"))]
fn across_backends_needs_mujoco_and_names_bad_scenarios() {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let out = folder("backends");
    let run = |args: &[&Path]| {
        Command::new(env!("CARGO_BIN_EXE_tandem-scenarios"))
            .arg("compare")
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("runs")
    };
    let stand = cases.join("stand.toml");
    let no_mujoco = run(&[&stand]);
    assert_eq!(no_mujoco.status.code(), Some(3));
    let message = String::from_utf8_lossy(&no_mujoco.stderr);
    assert!(message.contains("stand.toml") && message.contains("--features mujoco"), "{message}");
    let missing = out.join("missing.toml");
    let bad = run(&[&missing]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing.toml"));
    let one_folder = compare(&[&out]);
    assert_eq!(one_folder.status.code(), Some(2));
}
