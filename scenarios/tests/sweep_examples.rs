//! The shipped sweep examples (scenarios/sweeps/examples: GitHub Actions, Slurm, Kubernetes)
//! and the image they run (scenarios/sweeps/Dockerfile). The YAML parses, with the structure the
//! examples rely on (the workflow's shard from its job index, a merge after every shard, the
//! Job's SHARDS equal to its completions); the Dockerfile builds with the workspace's toolchain
//! and copies what the workspace and the examples need; and each example's shard command, run as
//! written with the index variables its scheduler would set, runs exactly its shard's trials.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use yaml_rust2::{Yaml, YamlLoader};

/// The repository root: the examples' commands run from there.
const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
const EXAMPLES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/sweeps/examples");
/// The sweep every example shards, relative to the repository root (and the image's WORKDIR).
const SWEEP_FILE: &str = "scenarios/sweeps/push-sweep.toml";

/// The trials of the small runs, and the shard (index 1 of 2) every run is told it is.
const TRIALS: u64 = 4;
const SHARD_INDEX: u64 = 1;
const SHARD_COUNT: u64 = 2;

/// One running example at a time: each runs two trials, and side by side on two cores they
/// would only slow one another.
static RUNNING: Mutex<()> = Mutex::new(());

fn example(name: &str) -> String {
    let path = Path::new(EXAMPLES).join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn yaml(name: &str) -> Yaml {
    let docs = YamlLoader::load_from_str(&example(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(docs.len(), 1, "{name} is one YAML document");
    docs.into_iter().next().unwrap()
}

/// A scalar as the text a scheduler would hand on (YAML's `8` and `"8"` alike).
fn scalar(y: &Yaml) -> Option<String> {
    match y {
        Yaml::String(s) | Yaml::Real(s) => Some(s.clone()),
        Yaml::Integer(i) => Some(i.to_string()),
        Yaml::Boolean(b) => Some(b.to_string()),
        _ => None,
    }
}

fn text<'a>(y: &'a Yaml, what: &str) -> &'a str {
    y.as_str().unwrap_or_else(|| panic!("{what} is a string: {y:?}"))
}

fn list<'a>(y: &'a Yaml, what: &str) -> &'a [Yaml] {
    y.as_vec().unwrap_or_else(|| panic!("{what} is a list: {y:?}"))
}

/// A mapping of scalars (an `env:` block); an absent block is empty.
fn scalar_map(y: &Yaml, what: &str) -> Vec<(String, String)> {
    if y.is_badvalue() {
        return Vec::new();
    }
    let hash = y.as_hash().unwrap_or_else(|| panic!("{what} is a mapping: {y:?}"));
    hash.iter()
        .map(|(k, v)| {
            let key = scalar(k).unwrap_or_else(|| panic!("{what}: key {k:?}"));
            let value = scalar(v).unwrap_or_else(|| panic!("{what}.{key} is a scalar: {v:?}"));
            (key, value)
        })
        .collect()
}

// ---- GitHub Actions ----

fn workflow() -> Yaml {
    yaml("github-actions.yml")
}

/// The `sweep` job's step that runs the shard: the one whose env sets TANDEM_SHARD.
fn shard_step(workflow: &Yaml) -> &Yaml {
    let steps = list(&workflow["jobs"]["sweep"]["steps"], "jobs.sweep.steps");
    let mut found = steps.iter().filter(|s| !s["env"]["TANDEM_SHARD"].is_badvalue());
    let step = found.next().expect("a sweep step sets TANDEM_SHARD in its env");
    assert!(found.next().is_none(), "one step sets TANDEM_SHARD");
    step
}

/// `${{ expr }}` replaced by `values[expr]`; an expression without a value fails the test.
fn substitute(text: &str, values: &BTreeMap<String, String>) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(start) = rest.find("${{") {
        out.push_str(&rest[..start]);
        let len = rest[start..].find("}}").unwrap_or_else(|| panic!("unclosed: {rest}"));
        let expr = rest[start + 3..start + len].trim();
        let value = values.get(expr).unwrap_or_else(|| panic!("no value for `{expr}`"));
        out.push_str(value);
        rest = &rest[start + len + 2..];
    }
    out.push_str(rest);
    out
}

#[test]
fn every_yaml_example_parses() {
    let mut names: Vec<String> = std::fs::read_dir(EXAMPLES)
        .expect("the examples folder")
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".yml") || n.ends_with(".yaml"))
        .collect();
    names.sort();
    assert_eq!(names, ["github-actions.yml", "k8s-indexed-job.yaml"]);
    for name in names {
        assert!(yaml(&name).as_hash().is_some_and(|h| !h.is_empty()), "{name} is a mapping");
    }
}

#[test]
fn github_workflow_shards_by_job_index_and_merges_after_every_shard() {
    let wf = workflow();
    let inputs = &wf["on"]["workflow_dispatch"]["inputs"];
    assert_eq!(scalar(&inputs["trials"]["default"]).as_deref(), Some("1000"));
    assert_eq!(scalar(&inputs["seed"]["default"]).as_deref(), Some("1"));
    assert_eq!(text(&wf["env"]["SWEEP"], "env.SWEEP"), SWEEP_FILE);

    let sweep = &wf["jobs"]["sweep"];
    assert_eq!(sweep["strategy"]["fail-fast"].as_bool(), Some(false), "fail-fast: false");
    let shards = list(&sweep["strategy"]["matrix"]["shard"], "strategy.matrix.shard");
    let shards: Vec<i64> = shards.iter().map(|s| s.as_i64().expect("an index")).collect();
    assert_eq!(shards, (0..8).collect::<Vec<_>>(), "8 shards, numbered as job-index is");

    let step = shard_step(&wf);
    assert_eq!(
        text(&step["env"]["TANDEM_SHARD"], "TANDEM_SHARD"),
        "${{ strategy.job-index }}/${{ strategy.job-total }}"
    );
    assert_eq!(text(&step["shell"], "the shard step's shell"), "bash");
    assert!(text(&step["run"], "run").contains("tandem-scenarios sweep "));

    let steps = list(&sweep["steps"], "jobs.sweep.steps");
    let runs = |steps: &[Yaml]| -> String {
        steps.iter().filter_map(|s| s["run"].as_str()).collect::<Vec<_>>().join("\n")
    };
    let uses = |steps: &[Yaml], action: &str| -> Vec<Yaml> {
        steps.iter().filter(|s| s["uses"].as_str() == Some(action)).cloned().collect()
    };
    assert!(runs(steps).contains("cargo build --release --locked -p tandem-scenarios"));
    assert!(runs(steps).contains("target/release\" >> \"$GITHUB_PATH\""));
    let uploads = uses(steps, "actions/upload-artifact@v4");
    assert!(
        uploads.iter().any(|u| {
            u["with"]["path"].as_str() == Some("${{ env.OUT }}/shard-${{ strategy.job-index }}")
        }),
        "the shard's folder is uploaded: {uploads:?}"
    );

    let merge = &wf["jobs"]["merge"];
    let needs = match &merge["needs"] {
        Yaml::String(s) => vec![s.clone()],
        other => list(other, "merge.needs").iter().map(|n| text(n, "a job").to_owned()).collect(),
    };
    assert_eq!(needs, ["sweep"], "merge needs the sweep");
    let steps = list(&merge["steps"], "jobs.merge.steps");
    let downloads = uses(steps, "actions/download-artifact@v4");
    assert!(
        downloads.iter().any(|d| {
            d["with"]["pattern"].as_str() == Some("sweep-shard-*")
                && d["with"]["merge-multiple"].as_bool() == Some(false)
        }),
        "every shard is downloaded to its own folder: {downloads:?}"
    );
    assert!(runs(steps).contains("tandem-scenarios sweep-merge "));
    assert!(!uses(steps, "actions/upload-artifact@v4").is_empty(), "the report is uploaded");
}

#[test]
fn github_shard_step_runs_its_shard() {
    let wf = workflow();
    let mut values = BTreeMap::new();
    values.insert("strategy.job-index".to_owned(), SHARD_INDEX.to_string());
    values.insert("strategy.job-total".to_owned(), SHARD_COUNT.to_string());
    for (name, default) in scalar_map(&input_defaults(&wf), "inputs") {
        values.insert(format!("inputs.{name}"), default);
    }
    let step = shard_step(&wf);
    // The workflow's env, then the job's, then the step's, as GitHub layers them.
    let mut env = Vec::new();
    for (block, what) in
        [(&wf["env"], "env"), (&wf["jobs"]["sweep"]["env"], "job env"), (&step["env"], "step env")]
    {
        for (k, v) in scalar_map(block, what) {
            env.push((k, substitute(&v, &values)));
        }
    }
    let script = substitute(text(&step["run"], "run"), &values);
    // `shell: bash` is this command line on GitHub's Linux runners.
    let args = ["--noprofile", "--norc", "-eo", "pipefail", "-c", script.as_str()];
    run_shard("github", "bash", &args, env);
}

/// `{name: default}` of the workflow_dispatch inputs.
fn input_defaults(wf: &Yaml) -> Yaml {
    let inputs = wf["on"]["workflow_dispatch"]["inputs"].as_hash().expect("inputs");
    let mut defaults = yaml_rust2::yaml::Hash::new();
    for (name, input) in inputs {
        defaults.insert(name.clone(), input["default"].clone());
    }
    Yaml::Hash(defaults)
}

// ---- Slurm ----

#[test]
fn slurm_script_is_an_array_of_the_sweep() {
    let script = example("slurm-array.sbatch");
    let directives: Vec<&str> =
        script.lines().filter_map(|l| l.strip_prefix("#SBATCH ")).map(str::trim).collect();
    for wanted in ["--array=0-7", "--cpus-per-task=2"] {
        assert!(directives.contains(&wanted), "#SBATCH {wanted}: {directives:?}");
    }
    for option in ["--time=", "--output="] {
        assert!(directives.iter().any(|d| d.starts_with(option)), "#SBATCH {option}");
    }
    // sbatch reads directives only before the first command.
    let lines: Vec<&str> = script.lines().collect();
    let first_command = lines.iter().position(|l| !l.trim().is_empty() && !l.starts_with('#'));
    let last_directive = lines.iter().rposition(|l| l.starts_with("#SBATCH"));
    assert!(last_directive < first_command, "every #SBATCH line comes before the commands");
    assert_eq!(lines[first_command.unwrap()], "set -euo pipefail");
    assert!(script.contains("--dependency=afterok:"), "the merge is shown");
    assert!(script.contains("sweep-merge"), "the merge is shown");
    let syntax = Command::new("bash")
        .arg("-n")
        .arg(Path::new(EXAMPLES).join("slurm-array.sbatch"))
        .output()
        .expect("bash runs");
    assert!(syntax.status.success(), "{}", String::from_utf8_lossy(&syntax.stderr));
}

#[test]
fn slurm_array_task_runs_its_shard() {
    // Task 5 of an array 4-5: shard 1 of 2, with the one CPU the task was given.
    let env = [
        ("SLURM_ARRAY_TASK_ID", "5"),
        ("SLURM_ARRAY_TASK_MIN", "4"),
        ("SLURM_ARRAY_TASK_COUNT", "2"),
        ("SLURM_CPUS_PER_TASK", "1"),
    ];
    let env = env.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let script = Path::new(EXAMPLES).join("slurm-array.sbatch");
    run_shard("slurm", "bash", &[script.to_str().unwrap()], env);
}

// ---- Kubernetes ----

fn job() -> Yaml {
    yaml("k8s-indexed-job.yaml")
}

fn container(job: &Yaml) -> &Yaml {
    let containers = list(&job["spec"]["template"]["spec"]["containers"], "containers");
    assert_eq!(containers.len(), 1, "one container");
    &containers[0]
}

/// The container's env: its `value`s, and the CPUs requested where a resourceFieldRef asks
/// for them (which Kubernetes rounds up to a whole number).
fn container_env(container: &Yaml) -> Vec<(String, String)> {
    list(&container["env"], "env")
        .iter()
        .map(|var| {
            let name = text(&var["name"], "an env name").to_owned();
            if let Some(value) = scalar(&var["value"]) {
                return (name, value);
            }
            let field = &var["valueFrom"]["resourceFieldRef"];
            assert_eq!(field["resource"].as_str(), Some("requests.cpu"), "{name}: {var:?}");
            let cpu = scalar(&container["resources"]["requests"]["cpu"]).expect("requests.cpu");
            let cpu: f64 = cpu.parse().expect("CPUs as a number, not millicores");
            (name, cpu.ceil().to_string())
        })
        .collect()
}

/// The script the container runs with `sh -c`.
fn pod_script(container: &Yaml) -> String {
    let mut argv: Vec<&str> =
        list(&container["command"], "command").iter().map(|a| text(a, "a command word")).collect();
    if !container["args"].is_badvalue() {
        argv.extend(list(&container["args"], "args").iter().map(|a| text(a, "an arg")));
    }
    assert_eq!(argv[..2], ["sh", "-c"], "the container runs sh -c SCRIPT");
    assert_eq!(argv.len(), 3, "one script: {argv:?}");
    argv[2].to_owned()
}

#[test]
fn k8s_job_is_indexed_with_shards_equal_to_completions() {
    let job = job();
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    assert_eq!(job["kind"].as_str(), Some("Job"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let completions = spec["completions"].as_i64().expect("completions");
    assert_eq!(completions, 8);
    assert_eq!(spec["parallelism"].as_i64(), Some(completions), "every shard at once");

    let container = container(&job);
    assert_eq!(container["image"].as_str(), Some("tandem-scenarios:latest"));
    let env: BTreeMap<String, String> = container_env(container).into_iter().collect();
    let shards: i64 = env["SHARDS"].parse().expect("SHARDS is a number");
    assert_eq!(shards, completions, "SHARDS is the Job's completions");
    assert_eq!(env["TRIALS"], "1000");
    assert_eq!(env["SEED"], "1");

    let script = pod_script(container);
    assert!(script.contains(r#"TANDEM_SHARD="${JOB_COMPLETION_INDEX}/${SHARDS}""#), "{script}");
    assert!(script.contains("tandem-scenarios sweep "), "{script}");
    let mounts = list(&container["volumeMounts"], "volumeMounts");
    let mount = mounts
        .iter()
        .find(|m| m["mountPath"].as_str() == Some(env["OUT"].as_str()))
        .expect("OUT is a mounted volume");
    let volumes = list(&job["spec"]["template"]["spec"]["volumes"], "volumes");
    assert!(volumes.iter().any(|v| v["name"] == mount["name"]), "the mount's volume is declared");
}

#[test]
fn k8s_pod_runs_its_shard() {
    let job = job();
    let container = container(&job);
    let mut env = container_env(container);
    // Pod 1 of 2 (SHARDS follows the Job's completions, here 2).
    env.push(("SHARDS".to_owned(), SHARD_COUNT.to_string()));
    env.push(("JOB_COMPLETION_INDEX".to_owned(), SHARD_INDEX.to_string()));
    let script = pod_script(container);
    run_shard("k8s", "sh", &["-c", script.as_str()], env);
}

// ---- Running a shard ----

/// A folder under the temporary directory, removed when dropped.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs `program args` from the repository root with `env` (later pairs win), the runner
/// first on PATH, `TRIALS=4` and `OUT` in a temporary folder; then checks that
/// `OUT/shard-1` holds shard 1 of 2 of push-sweep.toml (seed 1) and exactly its trials 1 and 3.
fn run_shard(name: &str, program: &str, args: &[&str], env: Vec<(String, String)>) {
    let sweep = Path::new(REPO).join(SWEEP_FILE);
    assert!(sweep.is_file(), "{} exists (the sweep every example runs)", sweep.display());
    let _one_at_a_time = RUNNING.lock().unwrap_or_else(|poisoned| poisoned.into_inner());

    let tmp = TempDir(
        std::env::temp_dir().join(format!("tandem-sweep-examples-{}-{name}", std::process::id())),
    );
    let _ = std::fs::remove_dir_all(&tmp.0);
    std::fs::create_dir_all(&tmp.0).unwrap();
    let out = tmp.0.join("out");

    let runner = Path::new(env!("CARGO_BIN_EXE_tandem-scenarios"));
    let mut path = vec![runner.parent().unwrap().to_path_buf()];
    path.extend(std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()));

    let mut command = Command::new(program);
    command.args(args).current_dir(REPO);
    // Nothing of this process's own environment that the examples read (a developer's
    // TANDEM_SHARD, or this test itself running inside a Slurm job).
    for (key, _) in std::env::vars_os() {
        let key = key.to_string_lossy();
        let read_by_examples = ["SWEEP", "TRIALS", "SEED", "OUT", "JOBS", "SHARDS"];
        if key.starts_with("TANDEM_")
            || key.starts_with("SLURM_")
            || key == "JOB_COMPLETION_INDEX"
            || read_by_examples.contains(&key.as_ref())
        {
            command.env_remove(key.as_ref());
        }
    }
    command.envs(env);
    command.env("PATH", std::env::join_paths(path).unwrap());
    command.env("TRIALS", TRIALS.to_string());
    command.env("OUT", &out);
    let output = command.output().unwrap_or_else(|e| panic!("{program}: {e}"));
    assert!(
        output.status.success(),
        "{name}: the example's command failed ({}):\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );

    let shard_dir = out.join(format!("shard-{SHARD_INDEX}"));
    let read = |file: &str| {
        let path = shard_dir.join(file);
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{name}: {}: {e}", path.display()))
    };
    let manifest: Value = serde_json::from_str(&read("sweep.json")).expect("sweep.json is JSON");
    assert_eq!(manifest["shard"]["index"], SHARD_INDEX, "{name}: {manifest}");
    assert_eq!(manifest["shard"]["count"], SHARD_COUNT, "{name}: {manifest}");
    assert_eq!(manifest["trials"], TRIALS, "{name}: {manifest}");
    assert_eq!(manifest["seed"], 1, "{name}: the examples' seed is 1: {manifest}");
    let file = manifest["scenario_file"].as_str().unwrap_or_default();
    assert!(file.ends_with("push-sweep.toml"), "{name}: the sweep run is {file:?}");

    let mut trials: Vec<u64> = read("trials.jsonl")
        .lines()
        .map(|line| {
            let record: Value = serde_json::from_str(line).expect("a trial line is JSON");
            record["trial"].as_u64().unwrap_or_else(|| panic!("{name}: no trial in {line}"))
        })
        .collect();
    trials.sort_unstable();
    let expected: Vec<u64> = (0..TRIALS).filter(|i| i % SHARD_COUNT == SHARD_INDEX).collect();
    assert_eq!(trials, expected, "{name}: the shard runs its trials, each once");
}

// ---- The image ----

/// The Dockerfile's instructions: continuation lines joined, comments left out.
fn dockerfile() -> Vec<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/Dockerfile");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut instructions = Vec::new();
    let mut current = String::new();
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('#') || (line.is_empty() && current.is_empty()) {
            continue;
        }
        match line.strip_suffix('\\') {
            Some(start) => current.push_str(start),
            None => {
                current.push_str(line);
                instructions.push(std::mem::take(&mut current));
            }
        }
    }
    instructions
}

#[test]
fn dockerfile_builds_with_the_workspace_toolchain_and_copies_what_runs() {
    let instructions = dockerfile();
    let workspace: toml::Table = std::fs::read_to_string(Path::new(REPO).join("Cargo.toml"))
        .unwrap()
        .parse()
        .expect("the workspace's Cargo.toml");
    let rust_version = workspace["workspace"]["package"]["rust-version"].as_str().unwrap();

    let froms: Vec<&String> = instructions.iter().filter(|i| i.starts_with("FROM ")).collect();
    assert_eq!(froms.len(), 2, "a builder and a runtime stage: {froms:?}");
    assert!(froms[0].starts_with(&format!("FROM rust:{rust_version}-bookworm ")), "{froms:?}");
    assert_eq!(froms[1], "FROM debian:bookworm-slim");
    let has = |wanted: &str| instructions.iter().any(|i| i.contains(wanted));
    assert!(has("cargo build --release --locked -p tandem-scenarios"));
    assert!(instructions.iter().any(|i| i.starts_with("ENV PKG_CONFIG=false")));
    assert!(has("/usr/local/bin/tandem-scenarios"));
    assert_eq!(instructions.last().unwrap(), r#"ENTRYPOINT ["tandem-scenarios"]"#);
    let last = |keyword: &str| instructions.iter().rfind(|i| i.starts_with(keyword)).unwrap();
    assert_eq!(last("WORKDIR "), "WORKDIR /opt/tandem");
    let user = last("USER ").trim_start_matches("USER ");
    assert!(!user.starts_with("root") && !user.starts_with('0'), "a non-root user: {user}");

    // Every source copied from the context exists, and every workspace member is copied.
    let copies: Vec<Vec<&str>> = instructions
        .iter()
        .filter(|i| i.starts_with("COPY ") && !i.contains("--from="))
        .map(|i| i.split_whitespace().skip(1).collect())
        .collect();
    let sources: Vec<&str> = copies.iter().flat_map(|c| c[..c.len() - 1].iter().copied()).collect();
    for source in &sources {
        assert!(Path::new(REPO).join(source).exists(), "COPY {source}: no such path");
    }
    let members = workspace["workspace"]["members"].as_array().unwrap();
    for member in members.iter().map(|m| m.as_str().unwrap()) {
        assert!(sources.contains(&member), "the workspace member {member} is copied");
    }
    for folder in ["cases", "sweeps"] {
        let copy = [format!("scenarios/{folder}"), format!("/opt/tandem/scenarios/{folder}")];
        assert!(copies.iter().any(|c| c[..] == copy[..]), "COPY {}", copy.join(" "));
    }
}
