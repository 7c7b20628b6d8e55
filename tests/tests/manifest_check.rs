//! `supervisor --check` on the shipped manifests runs every process's own `--check-config` on
//! the config file the manifest gives it: a config the process would refuse at start fails the
//! check, naming the process and the key.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::path::Path;
use std::process::Command;

fn check(manifest: &Path) -> (Option<i32>, String) {
    let o = Command::new(common::bin_dir().join("supervisor"))
        .arg("--manifest")
        .arg(manifest)
        .args(["--check", "--namespace", "t-e2e-check"])
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn check_runs_each_process_check_config() {
    let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
    for manifest in ["sim.toml", "robot.toml"] {
        let (code, err) = check(&deploy.join(manifest));
        assert_eq!(code, Some(0), "{manifest}: {err}");
    }

    // A copy of the manifest beside a config folder whose navigator.toml has a bad key.
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(deploy.join("sim.toml"), dir.path().join("sim.toml")).unwrap();
    std::os::unix::fs::symlink(deploy.join("worlds"), dir.path().join("worlds")).unwrap();
    let config = dir.path().join("config");
    std::fs::create_dir(&config).unwrap();
    for entry in std::fs::read_dir(deploy.join("config")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, config.join(path.file_name().unwrap())).unwrap();
    }
    let nav = config.join("navigator.toml");
    let text = std::fs::read_to_string(&nav).unwrap();
    assert!(
        text.contains("\nv_max_mps = "),
        "navigator.toml has no v_max_mps"
    );
    let bad: String = text
        .lines()
        .map(|l| {
            if l.starts_with("v_max_mps = ") {
                "v_max_mps = -1.0".to_owned()
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&nav, bad).unwrap();
    let (code, err) = check(&dir.path().join("sim.toml"));
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("process \"navigator\"") && err.contains("v_max_mps"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "only the navigator fails: {err}");
}
