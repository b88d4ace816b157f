//! `pki::export` and `pki::check_node_dir`, on files in temporary directories (offline, no
//! network): export copies exactly one node's three files, with the key the owner's alone, and
//! the node's check accepts that folder; the check refuses, naming the file, a folder carrying
//! the CA key or another node's key, a key others may read, or a missing file; export refuses a
//! target that is not one node's folder and writes nothing there.

#![cfg(feature = "zenoh")]

use std::path::{Path, PathBuf};
use tandem_shared::pki::{self, PkiError};

/// A fresh, empty directory for one test, removed when the test ends (even by a panic).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("tandem-pki-export-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A team folder in `root/team`: the CA, "f" and "leader".
fn team(root: &Path) -> PathBuf {
    let team = root.join("team");
    pki::init(&team, "test").unwrap();
    pki::issue(&team, "f", &[]).unwrap();
    pki::issue(&team, "leader", &[]).unwrap();
    team
}

fn file_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[cfg(unix)]
fn mode(path: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

#[test]
fn export_copies_exactly_the_nodes_three_files_and_the_node_accepts_them() {
    let tmp = TempDir::new("ok");
    let team = team(tmp.path());
    let to = tmp.path().join("robot").join("tls");
    let files = pki::export(&team, "f", &to).unwrap();
    assert_eq!(files, pki::node_files(&to, "f"));
    assert_eq!(file_names(&to), ["ca.pem", "f.key", "f.pem"]);
    for name in ["ca.pem", "f.key", "f.pem"] {
        assert_eq!(
            std::fs::read(to.join(name)).unwrap(),
            std::fs::read(team.join(name)).unwrap(),
            "{name}"
        );
    }
    #[cfg(unix)]
    {
        assert_eq!(mode(&to), 0o700);
        assert_eq!(mode(&to.join("f.key")), 0o600);
        assert_eq!(mode(&to.join("f.pem")), 0o644);
        assert_eq!(mode(&to.join("ca.pem")), 0o644);
    }
    assert_eq!(pki::check_node_dir(&to, "f").unwrap(), files);
}

#[test]
fn export_again_after_a_reissue_replaces_the_nodes_files() {
    let tmp = TempDir::new("again");
    let team = team(tmp.path());
    let to = tmp.path().join("f");
    pki::export(&team, "f", &to).unwrap();
    let old_key = std::fs::read(to.join("f.key")).unwrap();
    pki::issue(&team, "f", &["192.168.12.1".to_owned()]).unwrap();
    pki::export(&team, "f", &to).unwrap();
    let new_key = std::fs::read(to.join("f.key")).unwrap();
    assert_ne!(new_key, old_key);
    assert_eq!(new_key, std::fs::read(team.join("f.key")).unwrap());
    assert_eq!(
        std::fs::read(to.join("f.pem")).unwrap(),
        std::fs::read(team.join("f.pem")).unwrap()
    );
    assert_eq!(file_names(&to), ["ca.pem", "f.key", "f.pem"]);
}

#[test]
fn check_refuses_the_whole_team_folder_for_its_ca_key() {
    let tmp = TempDir::new("team");
    let team = team(tmp.path());
    let error = pki::check_node_dir(&team, "f").unwrap_err();
    assert!(
        matches!(&error, PkiError::CaKeyOnNode(path) if path == &team.join("ca.key")),
        "{error}"
    );
    assert!(error.to_string().contains(&team.join("ca.key").display().to_string()), "{error}");
}

#[test]
fn check_refuses_a_node_folder_with_the_ca_key_copied_in() {
    let tmp = TempDir::new("ca-key");
    let team = team(tmp.path());
    let to = tmp.path().join("f");
    pki::export(&team, "f", &to).unwrap();
    // As the key itself, under another case, or as the temporary file a crash left.
    for name in ["ca.key", "CA.KEY", ".ca.key.4242.tmp"] {
        let path = to.join(name);
        std::fs::copy(team.join("ca.key"), &path).unwrap();
        let error = pki::check_node_dir(&to, "f").unwrap_err();
        assert!(matches!(&error, PkiError::CaKeyOnNode(p) if p == &path), "{name}: {error}");
        std::fs::remove_file(&path).unwrap();
    }
    pki::check_node_dir(&to, "f").unwrap();
}

#[test]
fn check_refuses_another_nodes_key() {
    let tmp = TempDir::new("foreign");
    let team = team(tmp.path());
    let to = tmp.path().join("f");
    pki::export(&team, "f", &to).unwrap();
    let path = to.join("leader.key");
    std::fs::copy(team.join("leader.key"), &path).unwrap();
    let error = pki::check_node_dir(&to, "f").unwrap_err();
    assert!(matches!(&error, PkiError::ForeignKey(p) if p == &path), "{error}");
    assert!(error.to_string().contains(&path.display().to_string()), "{error}");
    // Another node's certificate is public: no reason to refuse.
    std::fs::remove_file(&path).unwrap();
    std::fs::copy(team.join("leader.pem"), to.join("leader.pem")).unwrap();
    pki::check_node_dir(&to, "f").unwrap();
}

#[cfg(unix)]
#[test]
fn check_refuses_a_key_that_others_may_read() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = TempDir::new("mode");
    let team = team(tmp.path());
    let to = tmp.path().join("f");
    pki::export(&team, "f", &to).unwrap();
    let key = to.join("f.key");
    for bad in [0o644, 0o640, 0o604, 0o620] {
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(bad)).unwrap();
        let error = pki::check_node_dir(&to, "f").unwrap_err();
        assert!(
            matches!(&error, PkiError::KeyPermissions { path, mode } if path == &key && *mode == bad),
            "{bad:o}: {error}"
        );
        let message = error.to_string();
        assert!(message.contains(&key.display().to_string()), "{message}");
        assert!(message.contains(&format!("{bad:04o}")), "{message}");
        assert!(message.contains(&format!("chmod 600 {}", key.display())), "{message}");
    }
    // The owner's alone, even without write: fine.
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).unwrap();
    pki::check_node_dir(&to, "f").unwrap();
}

#[test]
fn check_refuses_a_missing_file() {
    let tmp = TempDir::new("missing");
    let team = team(tmp.path());
    let to = tmp.path().join("f");
    for name in ["ca.pem", "f.pem", "f.key"] {
        pki::export(&team, "f", &to).unwrap();
        let path = to.join(name);
        std::fs::remove_file(&path).unwrap();
        let error = pki::check_node_dir(&to, "f").unwrap_err();
        assert!(matches!(&error, PkiError::Missing(p) if p == &path), "{name}: {error}");
        assert!(error.to_string().contains(&path.display().to_string()), "{error}");
    }
    let nowhere = tmp.path().join("nowhere");
    let error = pki::check_node_dir(&nowhere, "f").unwrap_err();
    assert!(matches!(&error, PkiError::Missing(p) if p == &nowhere), "{error}");
}

#[test]
fn export_refuses_a_target_that_is_not_one_nodes_folder() {
    let tmp = TempDir::new("refuse");
    let team = team(tmp.path());
    let ca_key = std::fs::read(team.join("ca.key")).unwrap();

    // The team folder itself: it holds the CA key.
    let error = pki::export(&team, "f", &team).unwrap_err();
    assert!(matches!(&error, PkiError::CaKeyOnNode(p) if p == &team.join("ca.key")), "{error}");

    // A folder holding a copy of the CA key, or another node's key: nothing written there.
    for (name, variant) in [("ca.key", "ca"), ("leader.key", "foreign")] {
        let to = tmp.path().join(variant);
        std::fs::create_dir_all(&to).unwrap();
        let path = to.join(name);
        std::fs::copy(team.join(name), &path).unwrap();
        let error = pki::export(&team, "f", &to).unwrap_err();
        match variant {
            "ca" => assert!(matches!(&error, PkiError::CaKeyOnNode(p) if p == &path), "{error}"),
            _ => assert!(matches!(&error, PkiError::ForeignKey(p) if p == &path), "{error}"),
        }
        assert_eq!(file_names(&to), [name], "{variant}");
    }
    assert_eq!(std::fs::read(team.join("ca.key")).unwrap(), ca_key);
}

#[test]
fn export_names_a_missing_source_file_and_refuses_bad_names() {
    let tmp = TempDir::new("source");
    let team = team(tmp.path());
    let to = tmp.path().join("g");
    let error = pki::export(&team, "g", &to).unwrap_err();
    assert!(matches!(&error, PkiError::Missing(p) if p == &team.join("g.pem")), "{error}");
    for bad in ["../f", "ca", "F"] {
        assert!(pki::export(&team, bad, &to).is_err(), "{bad}");
        assert!(pki::check_node_dir(&team, bad).is_err(), "{bad}");
    }
    assert!(!to.exists());
}
