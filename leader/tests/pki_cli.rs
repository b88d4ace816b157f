//! `tandem-leader pki` run as the operator runs it: init and issue write the team's files and
//! say so; bad invocations exit 2 with a message and write nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-leader-pki-{}-{name}", std::process::id()));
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
fn init_and_issue_write_the_team_files() {
    let dir = temp_dir("ok");
    let d = dir.to_str().unwrap();
    let init = tandem_leader(&["pki", "init", "--dir", d, "--team", "blue"]);
    assert!(init.status.success(), "{}", text(&init.stderr));
    let stdout = text(&init.stdout);
    assert!(stdout.contains("ca.pem") && stdout.contains("ca.key"), "{stdout}");

    let issue = tandem_leader(&[
        "pki",
        "issue",
        "--dir",
        d,
        "--name",
        "leader",
        "--host",
        "192.168.12.10",
        "--host",
        "leader.local",
    ]);
    assert!(issue.status.success(), "{}", text(&issue.stderr));
    let stdout = text(&issue.stdout);
    assert!(stdout.contains("leader.pem") && stdout.contains("leader.key"), "{stdout}");
    let issue = tandem_leader(&["pki", "issue", "--dir", d, "--name", "f"]);
    assert!(issue.status.success(), "{}", text(&issue.stderr));

    assert_eq!(
        file_names(&dir),
        ["ca.key", "ca.pem", "f.key", "f.pem", "leader.key", "leader.pem"]
    );
    for name in ["ca.pem", "leader.pem", "f.pem"] {
        let pem = std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(pem.starts_with("-----BEGIN CERTIFICATE-----"), "{name}: {pem}");
    }
    for name in ["ca.key", "leader.key", "f.key"] {
        let pem = std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(pem.starts_with("-----BEGIN PRIVATE KEY-----"), "{name}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(dir.join(name)).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o600, "{name}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_invocations_exit_2_with_a_message() {
    let dir = temp_dir("bad");
    let d = dir.to_str().unwrap();
    let cases: [(&[&str], &str); 4] = [
        // No CA yet: names the missing file.
        (&["pki", "issue", "--dir", d, "--name", "leader"], "ca.pem"),
        // Not a valid team name.
        (&["pki", "init", "--dir", d, "--team", "Blue Team"], "team name"),
        // Missing argument (clap).
        (&["pki", "init", "--dir", d], "--team"),
        // Unknown subcommand (clap).
        (&["pki", "revoke", "--dir", d], "revoke"),
    ];
    for (args, expected) in cases {
        let output = tandem_leader(args);
        assert_eq!(output.status.code(), Some(2), "{args:?}");
        let stderr = text(&output.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    assert!(!dir.join("ca.pem").exists());

    // A CA, then: init again and a bad node name are refused too.
    assert!(tandem_leader(&["pki", "init", "--dir", d, "--team", "blue"]).status.success());
    let ca = std::fs::read(dir.join("ca.pem")).unwrap();
    for (args, expected) in [
        (&["pki", "init", "--dir", d, "--team", "blue"][..], "refusing to overwrite"),
        (&["pki", "issue", "--dir", d, "--name", "../leader"][..], "not valid"),
        (&["pki", "issue", "--dir", d, "--name", "f", "--host", "bad host"][..], "bad host"),
    ] {
        let output = tandem_leader(args);
        assert_eq!(output.status.code(), Some(2), "{args:?}");
        let stderr = text(&output.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    assert_eq!(std::fs::read(dir.join("ca.pem")).unwrap(), ca);
    assert_eq!(file_names(&dir), ["ca.key", "ca.pem"]);
    let _ = std::fs::remove_dir_all(&dir);
}
