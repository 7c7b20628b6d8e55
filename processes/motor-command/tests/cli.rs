//! The command-line contract of `motor-command` (DESIGN.md section 8): `--check-config` accepts every
//! deploy config of this process and prints the effective config; a bad config or bad
//! arguments give one line naming the reason on stderr and a non-zero exit.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_motor-command");

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn check_config_accepts_the_deploy_files() {
    let mut checked = 0;
    for entry in std::fs::read_dir(repo().join("deploy/config")).unwrap() {
        let path = entry.unwrap().path();
        if path.file_name().and_then(|n| n.to_str()) != Some("motor-command.toml") {
            continue;
        }
        let o = run(&["--config", path.to_str().unwrap(), "--check-config"]);
        assert!(o.status.success(), "{}: {}", path.display(), stderr(&o));
        let printed = String::from_utf8(o.stdout).unwrap();
        // The printed config is the file's, complete, and parses again.
        let reparsed: motor_command::Config = toml::from_str(&printed).unwrap();
        let from_file: motor_command::Config =
            toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(reparsed, from_file);
        assert_eq!(
            reparsed,
            motor_command::Config::default(),
            "the deploy file documents the defaults"
        );
        checked += 1;
    }
    assert_eq!(checked, 1);
    // Without a file, the defaults.
    assert!(run(&["--check-config"]).status.success());
}

#[test]
fn bad_config_is_one_line_naming_the_file_and_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "retry_max_ms = 5000\n").unwrap();
    let o = run(&["--config", bad.to_str().unwrap(), "--check-config"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.contains("bad.toml") && e.contains("retry_max_ms"), "{e}");
    std::fs::write(&bad, "no_such_key = 1\n").unwrap();
    let e = stderr(&run(&["--config", bad.to_str().unwrap(), "--check-config"]));
    assert!(e.contains("unknown field") && e.lines().count() == 1, "{e}");
}

#[test]
fn bad_arguments_are_one_line_and_non_zero() {
    for args in [
        &[][..],
        &["--port"][..],
        &["--port", "/dev/null", "--namespace", "a/b"][..],
        &["--bogus"][..],
    ] {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = stderr(&o);
        assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
        assert!(e.starts_with("motor-command: "), "{e}");
    }
    assert!(run(&["--help"]).status.success());
}
