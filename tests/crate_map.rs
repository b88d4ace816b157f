//! The README's crate map must describe the workspace as it is: the same folders and crate
//! names as the members of the root `Cargo.toml`, and no crate depending on a workspace crate
//! that its row does not allow.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

fn read_toml(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse().unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Text between the first pair of backticks.
fn quoted(cell: &str) -> Option<&str> {
    let start = cell.find('`')? + 1;
    let len = cell[start..].find('`')?;
    Some(&cell[start..start + len])
}

struct Row {
    folder: String,
    krate: String,
    may_depend_on: Option<BTreeSet<String>>, // None: everything
}

fn crate_map() -> Vec<Row> {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    let section = readme.split("## Crate map").nth(1).expect("a '## Crate map' section");
    section
        .lines()
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| `"))
        .map(|line| {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            assert_eq!(cells.len(), 6, "a crate map row has four columns: {line}");
            let allowed = cells[4];
            let may_depend_on = match allowed {
                "everything" => None,
                "nothing in the workspace" => Some(BTreeSet::new()),
                list => Some(
                    list.split(',')
                        .map(|c| quoted(c).expect("crate names in backticks").to_string())
                        .collect(),
                ),
            };
            Row {
                folder: quoted(cells[1]).unwrap().trim_end_matches('/').to_string(),
                krate: quoted(cells[2]).unwrap().to_string(),
                may_depend_on,
            }
        })
        .collect()
}

#[test]
fn readme_crate_map_matches_the_workspace() {
    let manifest = read_toml(&root().join("Cargo.toml"));
    let members: BTreeSet<String> = manifest["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap().to_string())
        .collect();
    let rows = crate_map();
    let folders: BTreeSet<String> = rows.iter().map(|r| r.folder.clone()).collect();
    assert_eq!(folders, members, "README crate map folders vs workspace members");

    let workspace_crates: BTreeSet<String> = rows.iter().map(|r| r.krate.clone()).collect();
    for row in &rows {
        let crate_manifest = read_toml(&root().join(&row.folder).join("Cargo.toml"));
        let name = crate_manifest["package"]["name"].as_str().unwrap();
        assert_eq!(name, row.krate, "crate in folder {}", row.folder);
        let used: BTreeSet<String> = ["dependencies", "build-dependencies"]
            .iter()
            .filter_map(|section| crate_manifest.get(*section).and_then(|d| d.as_table()))
            .flat_map(|deps| deps.keys().cloned())
            .filter(|dep| workspace_crates.contains(dep))
            .collect();
        if let Some(allowed) = &row.may_depend_on {
            let extra: Vec<_> = used.difference(allowed).collect();
            assert!(
                extra.is_empty(),
                "{} depends on {extra:?}, which its row does not allow",
                row.krate
            );
        }
    }
}
