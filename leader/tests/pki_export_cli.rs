//! `tandem-leader pki export` run as the operator runs it: it writes the node's three files
//! into the robot's folder and says so; a target that is not one node's folder exits 2 naming
//! the file, and nothing is written there.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("tandem-leader-pki-export-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn tandem_leader(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem-leader")).args(args).output().unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn file_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn export_writes_one_nodes_folder_and_refuses_the_team_folder() {
    let root = temp_dir("cli");
    let team = root.join("team");
    let t = team.to_str().unwrap();
    assert!(tandem_leader(&["pki", "init", "--dir", t, "--team", "blue"]).status.success());
    for name in ["f", "leader"] {
        assert!(tandem_leader(&["pki", "issue", "--dir", t, "--name", name]).status.success());
    }

    let to = root.join("f");
    let export =
        tandem_leader(&["pki", "export", "--dir", t, "--name", "f", "--to", to.to_str().unwrap()]);
    assert!(export.status.success(), "{}", text(&export.stderr));
    let stdout = text(&export.stdout);
    for name in ["ca.pem", "f.pem", "f.key"] {
        assert!(stdout.contains(&to.join(name).display().to_string()), "{name}: {stdout}");
    }
    assert_eq!(file_names(&to), ["ca.pem", "f.key", "f.pem"]);

    // Into the team folder itself, or a folder with another node's key: exit 2, the file named.
    let foreign = root.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::copy(team.join("leader.key"), foreign.join("leader.key")).unwrap();
    for (target, offending) in
        [(&team, team.join("ca.key")), (&foreign, foreign.join("leader.key"))]
    {
        let output = tandem_leader(&[
            "pki",
            "export",
            "--dir",
            t,
            "--name",
            "f",
            "--to",
            target.to_str().unwrap(),
        ]);
        assert_eq!(output.status.code(), Some(2), "{}", target.display());
        let stderr = text(&output.stderr);
        assert!(stderr.contains(&offending.display().to_string()), "{stderr}");
    }
    assert_eq!(file_names(&foreign), ["leader.key"]);
    let _ = std::fs::remove_dir_all(&root);
}
