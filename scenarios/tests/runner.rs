//! The scenario runner end to end: shipped files validate and pass, bad files exit 2, seeds
//! fix the run, the rod holds, outputs are what docs/conventions.md, Interface 2 promises.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tandem_scenarios::catalog;
use tandem_scenarios::runner::{self, Backend, RunOptions};
use tandem_scenarios::scenario::Scenario;

fn cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem-scenarios")).args(args).output().expect("runs")
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-runner-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn scenario_file(name: &str, text: &str) -> PathBuf {
    let dir = out_dir(&format!("files-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

const SHORT: &str = r#"
description = "short PD stand with noise and latency"
duration_s = 1.5
criteria = ["base_height_mean_m > 0.2"]
[metrics]
settle_s = 0.5
[[robot]]
name = "go2"
position_m = [0.0, 0.0, 0.29]
controller = { kind = "pd_stand" }
[sensors.noise]
joint_position_rad = 0.002
joint_velocity_radps = 0.05
gyro_radps = 0.01
[latency]
histogram = [0.2, 0.6, 0.2]
"#;

#[test]
fn every_shipped_scenario_validates() {
    let entries = catalog::list(&catalog::cases_dir()).expect("all valid");
    let names: Vec<String> = entries
        .iter()
        .map(|(p, _)| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    for required in ["stand", "stand-push", "rod-hand"] {
        assert!(names.iter().any(|n| n == required), "{required} is shipped: {names:?}");
    }
    for (path, description) in entries {
        assert!(!description.is_empty(), "{} has a description", path.display());
        let out = cli(&["validate", path.to_str().unwrap()]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn an_edited_scenario_runs_only_once_validated_again() {
    let file = catalog::cases_dir().join("rod-hand.toml");
    let valid = Scenario::from_file(&file).unwrap();
    assert_eq!(valid.world().robots.len(), valid.robots.len());
    assert!(valid.world().rod.is_some(), "the rod is resolved to its robot");
    // `runner::run` takes only a ValidScenario: an edit goes back through `validate`.
    let mut edited = valid.into_scenario();
    edited.robots[0].model = "no-such-model.xml".into();
    let err = edited.validate().unwrap_err().to_string();
    assert!(err.contains("robot[0].model") && err.contains("rod-hand.toml"), "{err}");
    let mut edited = Scenario::from_file(&file).unwrap().into_scenario();
    edited.duration_s = f64::NAN;
    assert!(edited.validate().unwrap_err().to_string().contains("duration_s"));
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let path = scenario_file("seeded", SHORT);
    let scenario = Scenario::from_file(&path).unwrap();
    let run = |seed, name: &str| {
        let options = RunOptions {
            backend: Backend::Rapier,
            seed: Some(seed),
            out_dir: out_dir(name),
            progress: false,
            distributed: None,
        };
        runner::run(&scenario, &options).unwrap()
    };
    let (a, b, c) = (run(1, "seed-a"), run(1, "seed-b"), run(2, "seed-c"));
    assert_eq!(a.digest, b.digest);
    assert_ne!(a.digest, c.digest, "noise and latency depend on the seed");
    assert_eq!(a.metrics, b.metrics);
    assert!(a.passed);
}

#[test]
fn rod_joint_stays_closed_while_the_hand_moves() {
    let scenario = Scenario::from_file(&catalog::cases_dir().join("rod-hand.toml")).unwrap();
    let dir = out_dir("rod");
    let summary = runner::run(
        &scenario,
        &RunOptions {
            backend: Backend::Rapier,
            seed: None,
            out_dir: dir.clone(),
            progress: false,
            distributed: None,
        },
    )
    .unwrap();
    let gap = summary.metrics["rod_joint_gap_max_m"].unwrap();
    assert!(gap < 1e-3, "gap {gap}");
    assert!(summary.metrics["hand_force_max_n"].unwrap() > 1.0, "the hand works");
    assert!(summary.passed && !summary.fell);
    assert!(dir.join("rod.svg").exists());
}

#[test]
fn run_writes_summary_mcap_and_plots_and_exits_by_outcome() {
    let path = scenario_file("cli-pass", SHORT);
    let dir = out_dir("cli-pass");
    let out = cli(&["run", path.to_str().unwrap(), "--out", dir.to_str().unwrap(), "--seed", "5"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "scenario_file",
        "backend",
        "seed",
        "dt_s",
        "versions",
        "sim_time_s",
        "wall_time_s",
        "real_time_factor",
        "fell",
        "passed",
        "metrics",
        "criteria",
    ] {
        assert!(summary.get(key).is_some(), "summary.json has {key}");
    }
    assert_eq!(summary["scenario"], "cli-pass");
    assert_eq!(summary["backend"], "rapier");
    assert_eq!(summary["seed"], 5);
    assert_eq!(summary["criteria"][0]["op"], ">");
    assert!(dir.join("run.mcap").exists() && !dir.join("run.mcap.partial").exists());
    assert!(dir.join("go2_base.svg").exists() && dir.join("go2_forces.svg").exists());
    // The log holds sensors, commands and ground truth on their own channels.
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let topics: Vec<String> = mcap_topics(&bytes);
    for topic in [
        "/go2/joint_states",
        "/go2/imu",
        "/go2/joint_command",
        "/sim/go2/odometry",
        "/sim/go2/foot_contacts",
        "/sim/go2/external_wrench",
    ] {
        assert!(topics.iter().any(|t| t == topic), "{topic} in {topics:?}");
    }

    // An unmet criterion exits 1.
    let failing = scenario_file(
        "cli-fail",
        &SHORT.replace("base_height_mean_m > 0.2", "base_height_mean_m > 0.5"),
    );
    let out =
        cli(&["run", failing.to_str().unwrap(), "--out", out_dir("cli-fail").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    // A robot with its motors off falls: exit 1, unless the scenario expects it.
    let falls = r#"
duration_s = 3.0
[[robot]]
name = "go2"
position_m = [0.0, 0.0, 0.29]
controller = { kind = "passive" }
"#;
    let file = scenario_file("cli-fall", falls);
    let dir = out_dir("cli-fall");
    let out = cli(&["run", file.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stdout));
    let summary: Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["fell"], true);
    let expected = scenario_file("cli-expected-fall", &format!("expect_fall = true\n{falls}"));
    let out = cli(&[
        "run",
        expected.to_str().unwrap(),
        "--out",
        out_dir("cli-expected-fall").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
}

/// Channel topics of an MCAP file (read with the mcap crate's streaming reader).
fn mcap_topics(bytes: &[u8]) -> Vec<String> {
    let mut topics: Vec<String> = mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    topics.sort();
    topics.dedup();
    topics
}

#[test]
fn bad_scenario_files_exit_2_naming_file_key_and_expectation() {
    let valid = "duration_s = 1.0\n[[robot]]\nname = \"go2\"\nposition_m = [0.0, 0.0, 0.29]\ncontroller = { kind = \"pd_stand\" }\n";
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("unknown-key", format!("{valid}colour = \"red\"\n"), vec!["unknown field `colour`"]),
        ("unknown-top-key", format!("durations = 2\n{valid}"), vec!["unknown field `durations`"]),
        (
            "wrong-type",
            valid.replace("duration_s = 1.0", "duration_s = \"long\""),
            vec!["duration_s", "invalid type"],
        ),
        (
            "out-of-range",
            format!("{valid}[physics]\ndt_s = 0.05\n"),
            vec!["physics.dt_s", "expected 0 < dt_s"],
        ),
        ("bad-friction", format!("{valid}[physics]\nfriction = -1\n"), vec!["physics.friction"]),
        (
            "missing-key",
            valid.replace("position_m = [0.0, 0.0, 0.29]\n", ""),
            vec!["missing field `position_m`"],
        ),
        ("bad-controller", valid.replace("pd_stand", "dance"), vec!["unknown variant `dance`"]),
        (
            "bad-criterion",
            format!("criteria = [\"height >> 1\"]\n{valid}"),
            vec!["criteria[0]", "unknown operator"],
        ),
        (
            "rod-robot",
            format!(
                "{valid}[rod]\nrobot = \"ghost\"\nmount_m = [0,0,0]\ndirection = [1,0,0]\nlength_m = 1\nmass_kg = 1\nend = \"hand\"\n"
            ),
            vec!["rod.robot", "no robot named 'ghost'"],
        ),
        (
            "missing-model",
            valid.replace("name = \"go2\"", "name = \"go2\"\nmodel = \"nowhere.xml\""),
            vec!["robot[0].model", "cannot read model file"],
        ),
        (
            "bad-keyframe",
            valid.replace("name = \"go2\"", "name = \"go2\"\njoints = \"crouch\""),
            vec!["robot[0].joints", "no keyframe 'crouch'"],
        ),
        (
            "duplicate-robot",
            format!(
                "{valid}[[robot]]\nname = \"go2\"\nposition_m = [1.0, 0.0, 0.29]\ncontroller = {{ kind = \"passive\" }}\n"
            ),
            vec!["robot[1].name", "used twice"],
        ),
        ("not-toml", "duration_s = = 1".to_string(), vec!["TOML parse error"]),
    ];
    for (name, text, words) in cases {
        let path = scenario_file(name, &text);
        for command in [
            vec!["validate", path.to_str().unwrap()],
            vec!["run", path.to_str().unwrap(), "--out", "/nonexistent-should-not-be-created"],
        ] {
            let out = cli(&command);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} {command:?}: {stderr}");
            assert!(
                stderr.contains(&path.display().to_string()),
                "{name}: the message names the file: {stderr}"
            );
            for word in &words {
                assert!(stderr.contains(word), "{name}: expected '{word}' in: {stderr}");
            }
        }
    }
    assert!(!Path::new("/nonexistent-should-not-be-created").exists());
    let out = cli(&["validate", "/nonexistent/scenario.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("cannot read scenario /nonexistent/scenario.toml")
    );
}
