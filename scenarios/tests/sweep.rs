//! The sweep engine end to end, with the real runner binary for every trial: shards merged
//! equal the unsharded sweep trial for trial, a killed sweep resumes where it stopped, a
//! crashing or hanging trial is recorded and the sweep goes on, and bad input is named.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use tandem_scenarios::scenario::{ForceProfile, Scenario};
use tandem_scenarios::sweep::results::{Manifest, Outcome, Shard, TrialRecord, read_trials};
use tandem_scenarios::sweep::spec::trial_seed;
use tandem_scenarios::sweep::{SweepOptions, merge, run_sweep};

const RUNNER: &str = env!("CARGO_BIN_EXE_tandem-scenarios");

/// A fresh folder for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A quick sweep: a robot held by joint PD for 1 s on drawn ground and payload, a grid key
/// and a choice among them.
const QUICK: &str = r#"
duration_s = 1.0
criteria = ["fell < 0.5", "base_height_min_m > 0.2"]

[[robot]]
name = "go2"
position_m = [0.0, 0.0, 0.3]
controller = { kind = "pd_stand" }

[[robot.payload]]
mass_kg = 1.0
position_m = [0.0, 0.0, 0.1]
half_extents_m = [0.1, 0.1, 0.05]

[sweep]
worst_by = "tilt_max_rad"

[sweep.vary]
"physics.friction" = { uniform = [0.4, 1.0] }
"robot[0].payload[0].mass_kg" = { log_uniform = [0.5, 8.0] }
"robot[0].yaw_rad" = { grid = [0.0, 1.5] }
"sensors.noise.gyro_radps" = { choice = [0.0, 0.005] }
"#;

fn quick_file(dir: &Path) -> PathBuf {
    let file = dir.join("quick.toml");
    std::fs::write(&file, QUICK).unwrap();
    file
}

fn options(file: &Path, out: &Path, trials: u64, jobs: usize, shard: Shard) -> SweepOptions {
    SweepOptions {
        file: file.to_path_buf(),
        trials: Some(trials),
        seed: 11,
        out: out.to_path_buf(),
        jobs,
        shard,
        backend: "rapier".into(),
        timeout: None,
        runner: RUNNER.into(),
        progress: false,
    }
}

fn without_wall_time(records: &[TrialRecord]) -> Vec<TrialRecord> {
    records.iter().map(TrialRecord::without_wall_time).collect()
}

#[test]
fn merged_shards_equal_the_unsharded_sweep_trial_for_trial() {
    let dir = temp_dir("shards");
    let file = quick_file(&dir);
    let whole = run_sweep(&options(&file, &dir.join("whole"), 6, 2, Shard::WHOLE)).unwrap();
    assert_eq!((whole.recorded, whole.trials), (6, 6));
    let mut expected = read_trials(&dir.join("whole")).unwrap();
    expected.sort_by_key(|r| r.trial);
    assert!(expected.iter().all(|r| r.outcome == Outcome::Completed), "{expected:?}");
    // The trials differ from one another: the draws reach the runs.
    assert!(expected.windows(2).all(|w| w[0].metrics != w[1].metrics));
    let shards: Vec<PathBuf> = (0..3)
        .map(|index| {
            let out = dir.join(format!("shard-{index}"));
            run_sweep(&options(&file, &out, 6, 1, Shard { index, count: 3 })).unwrap();
            let trials: Vec<u64> = read_trials(&out).unwrap().iter().map(|r| r.trial).collect();
            assert_eq!(trials, [index, index + 3], "shard {index}");
            out
        })
        .collect();
    let (merged, missing) = merge(&shards, &dir.join("merged")).unwrap();
    assert!(missing.is_empty());
    assert_eq!(merged.recorded, 6);
    let joined = read_trials(&dir.join("merged")).unwrap();
    assert_eq!(without_wall_time(&joined), without_wall_time(&expected));
    assert_eq!(merged.falls, whole.falls);
    assert_eq!(merged.metrics, whole.metrics);
    // Each trial's command re-runs it alone, to the same metrics.
    let trial = &expected[4];
    let words: Vec<String> = shell_words(&trial.command.replace("out/quick-trial-4", "RERUN"));
    assert_eq!(words[0], "tandem-scenarios");
    let rerun = dir.join("rerun");
    let args: Vec<String> =
        words[1..].iter().map(|w| w.replace("RERUN", &rerun.display().to_string())).collect();
    let status = Command::new(RUNNER).args(&args).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rerun.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["metrics"], serde_json::to_value(&trial.metrics).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A shell line's words, through the shell itself.
fn shell_words(line: &str) -> Vec<String> {
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!("for w in {line}; do printf '%s\\n' \"$w\"; done"))
        .output()
        .unwrap();
    String::from_utf8(out.stdout).unwrap().lines().map(String::from).collect()
}

#[test]
fn a_killed_sweep_resumes_where_it_stopped() {
    let dir = temp_dir("resume");
    let file = quick_file(&dir);
    let out = dir.join("sweep");
    run_sweep(&options(&file, &out, 5, 2, Shard::WHOLE)).unwrap();
    let trials = out.join("trials.jsonl");
    let full = std::fs::read_to_string(&trials).unwrap();
    let expected = {
        let mut r = read_trials(&out).unwrap();
        r.sort_by_key(|r| r.trial);
        without_wall_time(&r)
    };
    // Killed while writing its third line: two whole lines and half of one.
    let lines: Vec<&str> = full.lines().collect();
    let kept = format!("{}\n{}\n", lines[0], lines[1]);
    std::fs::write(&trials, format!("{kept}{}", &lines[2][..lines[2].len() / 2])).unwrap();
    let summary = run_sweep(&options(&file, &out, 5, 2, Shard::WHOLE)).unwrap();
    assert_eq!(summary.recorded, 5);
    let after = std::fs::read_to_string(&trials).unwrap();
    assert!(after.starts_with(&kept), "the two whole lines were kept as written");
    let mut resumed = read_trials(&out).unwrap();
    resumed.sort_by_key(|r| r.trial);
    assert_eq!(without_wall_time(&resumed), expected);
    // A finished sweep run again runs nothing and changes nothing.
    run_sweep(&options(&file, &out, 5, 2, Shard::WHOLE)).unwrap();
    assert_eq!(std::fs::read_to_string(&trials).unwrap(), after);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_crashing_or_hanging_trial_is_recorded_and_the_sweep_goes_on() {
    use std::os::unix::fs::PermissionsExt;
    let dir = temp_dir("crash");
    let file = quick_file(&dir);
    // The real runner, except that trial 1 dies of SIGSEGV and trial 2 hangs.
    let (crash, hang) = (trial_seed(11, 1), trial_seed(11, 2));
    let wrapper = dir.join("runner.sh");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\ncase \"$*\" in\n  *\"--seed {crash} \"*) kill -SEGV $$ ;;\n  \
             *\"--seed {hang} \"*) exec sleep 60 ;;\nesac\nexec '{RUNNER}' \"$@\"\n"
        ),
    )
    .unwrap();
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    let mut o = options(&file, &dir.join("sweep"), 4, 2, Shard::WHOLE);
    o.runner = wrapper;
    o.timeout = Some(Duration::from_secs(8));
    let summary = run_sweep(&o).unwrap();
    assert_eq!(summary.recorded, 4);
    let mut records = read_trials(&o.out).unwrap();
    records.sort_by_key(|r| r.trial);
    let outcomes: Vec<Outcome> = records.iter().map(|r| r.outcome).collect();
    assert_eq!(
        outcomes,
        [Outcome::Completed, Outcome::Crashed, Outcome::TimedOut, Outcome::Completed]
    );
    assert!(records[1].error.as_ref().unwrap().contains("signal 11"), "{:?}", records[1]);
    assert_eq!(summary.outcomes["crashed"], 1);
    assert_eq!(summary.outcomes["timed_out"], 1);
    // The report puts them first among the worst.
    let worst: Vec<u64> = summary.worst.iter().take(2).map(|w| w.trial).collect();
    assert_eq!(worst, [1, 2]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_named_and_another_sweeps_folder_is_refused() {
    let dir = temp_dir("bad");
    let file = quick_file(&dir);
    let sweep = |args: &[&str]| {
        let out = Command::new(RUNNER).arg("sweep").args(args).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let file_arg = file.display().to_string();
    let out = dir.join("a").display().to_string();
    // A key the scenario does not have.
    let typo = dir.join("typo.toml");
    std::fs::write(&typo, QUICK.replace("\"physics.friction\"", "\"physics.fricton\"")).unwrap();
    let (code, err) = sweep(&[&typo.display().to_string(), "--trials", "2", "--out", &out]);
    assert_eq!(code, Some(2));
    assert!(err.contains("fricton"), "{err}");
    // A draw that is not one.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, QUICK.replace("uniform = [0.4, 1.0]", "uniform = [1.0, 0.4]")).unwrap();
    let (code, err) = sweep(&[&bad.display().to_string(), "--trials", "2", "--out", &out]);
    assert_eq!(code, Some(2));
    assert!(err.contains("physics.friction") && err.contains("low < high"), "{err}");
    for (shard, wanted) in [("2/2", "--shard 2/2"), ("x", "--shard x")] {
        let (code, err) = sweep(&[&file_arg, "--trials", "2", "--out", &out, "--shard", shard]);
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(wanted), "{err}");
    }
    // One sweep in the folder; another seed, trial count or shard is refused.
    let (code, err) = sweep(&[&file_arg, "--trials", "2", "--seed", "3", "--out", &out]);
    assert_eq!(code, Some(0), "{err}");
    for args in [["--seed", "4", "--trials", "2"], ["--seed", "3", "--trials", "3"]] {
        let (code, err) = sweep(&[&[file_arg.as_str(), "--out", &out][..], &args[..]].concat());
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains("another sweep: sweep_id"), "{err}");
    }
    let (code, err) =
        sweep(&[&file_arg, "--trials", "2", "--seed", "3", "--out", &out, "--shard", "0/2"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("shard count"), "{err}");
    // Shards of different sweeps are not merged.
    let other = dir.join("b").display().to_string();
    let (code, _) = sweep(&[&file_arg, "--trials", "2", "--seed", "5", "--out", &other]);
    assert_eq!(code, Some(0));
    let merged = Command::new(RUNNER)
        .args(["sweep-merge", &out, &other, "--out"])
        .arg(dir.join("m"))
        .output()
        .unwrap();
    assert_eq!(merged.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&merged.stderr).contains("another sweep"));
    assert!(Manifest::read(&dir.join("m")).unwrap().is_none(), "nothing half-merged");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_push_is_the_impulse_that_gives_the_loaded_robot_its_speed_change() {
    let dir = temp_dir("push");
    let text = QUICK.to_string()
        + "\n[[force]]\nbody = \"go2\"\nkind = \"push\"\nspeed_mps = 1.2\n\
           direction_deg = 120.0\nat_s = 0.5\nduration_s = 0.04\n";
    let file = dir.join("push.toml");
    std::fs::write(&file, &text).unwrap();
    let scenario = Scenario::from_file(&file).unwrap();
    let robot = &scenario.world().robots[0];
    let mass = robot.model.total_mass() + 1.0;
    let ForceProfile::Impulse { impulse_ns, at_s, duration_s, every_s } =
        scenario.forces[0].profile
    else {
        panic!("a push is an impulse once validated");
    };
    let direction = 120f64.to_radians();
    let expected = [mass * 1.2 * direction.cos(), mass * 1.2 * direction.sin(), 0.0];
    for (got, want) in impulse_ns.iter().zip(expected) {
        assert!((got - want).abs() < 1e-9, "{impulse_ns:?} against {expected:?}");
    }
    assert_eq!((at_s, duration_s, every_s), (0.5, 0.04, None));
    // A heavier payload takes a larger impulse for the same speed change.
    let heavier =
        Scenario::from_file_with(&file, &["robot[0].payload[0].mass_kg=5.0".parse().unwrap()])
            .unwrap();
    let ForceProfile::Impulse { impulse_ns: heavy, .. } = heavier.forces[0].profile else {
        panic!()
    };
    let ratio = heavy[0] / impulse_ns[0];
    assert!((ratio - (mass + 4.0) / mass).abs() < 1e-12, "{ratio}");
    // No push on the rod, and no negative speed change.
    for (from, to) in
        [("speed_mps = 1.2", "speed_mps = -1.0"), ("body = \"go2\"\nkind", "body = \"rod\"\nkind")]
    {
        std::fs::write(&file, text.replacen(from, to, 1)).unwrap();
        assert!(Scenario::from_file(&file).is_err(), "{to}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sweep_stopped_by_sigint_records_no_half_trial_and_the_same_command_goes_on() {
    let dir = temp_dir("sigint");
    let file = quick_file(&dir);
    let out = dir.join("sweep");
    let args = |extra: &[&str]| {
        let mut a: Vec<String> =
            ["sweep", &file.display().to_string(), "--trials", "6"].map(String::from).to_vec();
        a.extend(["--seed", "11", "--jobs", "1", "--out"].map(String::from));
        a.push(out.display().to_string());
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let mut sweep = Command::new(RUNNER).args(args(&[])).spawn().unwrap();
    let trials = out.join("trials.jsonl");
    let lines = || std::fs::read_to_string(&trials).map_or(0, |t| t.lines().count());
    let started = std::time::Instant::now();
    while lines() == 0 {
        assert!(started.elapsed() < Duration::from_secs(120), "no trial ended");
        std::thread::sleep(Duration::from_millis(20));
    }
    let kill = Command::new("kill").args(["-INT", &sweep.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let status = sweep.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status:?}");
    let recorded = read_trials(&out).unwrap();
    assert!(!recorded.is_empty() && recorded.len() < 6, "{}", recorded.len());
    let text = std::fs::read_to_string(&trials).unwrap();
    assert!(text.ends_with('\n'), "every line is whole");
    // The trial in progress was not recorded as crashed: it is run again.
    assert!(recorded.iter().all(|r| r.outcome == Outcome::Completed), "{recorded:?}");
    let resumed = Command::new(RUNNER).args(args(&[])).output().unwrap();
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    let mut all: Vec<u64> = read_trials(&out).unwrap().iter().map(|r| r.trial).collect();
    all.sort_unstable();
    assert_eq!(all, [0, 1, 2, 3, 4, 5]);
    assert!(std::fs::read_to_string(&trials).unwrap().starts_with(&text));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_shipped_sweep_validates_with_its_first_draw() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 2, "{files:?}");
    for file in &files {
        let out = Command::new(RUNNER).arg("validate").arg(file).output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}: {}",
            file.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("a sweep of"), "{stdout}");
    }
    // A key its schema does not have fails validation, named.
    let temp = temp_dir("validate");
    let typo = temp.join("typo.toml");
    std::fs::write(&typo, QUICK.replace("\"robot[0].yaw_rad\"", "\"robot[0].yaw_deg\"")).unwrap();
    let out = Command::new(RUNNER).arg("validate").arg(&typo).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("yaw_deg"));
    let _ = std::fs::remove_dir_all(&temp);
}
