//! Every binary prints its man page and its shell completions (`--print-man`,
//! `--print-completions SHELL`), which `scripts/install-robot.sh` installs: a roff page named
//! after the binary that documents its flags, and completion scripts that the shells accept.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::process::Command;

const BINARIES: [&str; 10] = [
    "camera-capture",
    "door-relocation",
    "door-vision",
    "lidar-stream",
    "motor-command",
    "navigator",
    "robot-sim",
    "robotctl",
    "scan-correction",
    "supervisor",
];

fn print(bin: &str, args: &[&str]) -> (Option<i32>, String, String) {
    let o = testkit::run(common::bin_dir().join(bin).to_str().unwrap(), args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        testkit::stderr(&o),
    )
}

#[test]
fn every_binary_prints_its_man_page_and_completions() {
    let tmp = tempfile::tempdir().unwrap();
    for bin in BINARIES {
        let (code, man, err) = print(bin, &["--print-man"]);
        assert_eq!(code, Some(0), "{bin}: {err}");
        assert!(man.contains(&format!(".TH {bin} 1")), "{bin}: {man}");
        assert!(
            man.contains("namespace"),
            "{bin}: the man page lists no --namespace"
        );
        // each shell's way to name the flag
        for (shell, flag) in [
            ("bash", "--namespace"),
            ("zsh", "--namespace"),
            ("fish", "-l namespace"),
        ] {
            let (code, script, err) = print(bin, &["--print-completions", shell]);
            assert_eq!(code, Some(0), "{bin} {shell}: {err}");
            assert!(script.contains(flag), "{bin} {shell}: {script}");
        }
        // bash parses the completion script it would source
        let (_, script, _) = print(bin, &["--print-completions", "bash"]);
        let file = tmp.path().join(format!("{bin}.bash"));
        std::fs::write(&file, script).unwrap();
        let syntax = Command::new("bash").arg("-n").arg(&file).output().unwrap();
        assert!(
            syntax.status.success(),
            "{bin}: {}",
            String::from_utf8_lossy(&syntax.stderr)
        );
    }
    let (code, _, err) = print("robotctl", &["--print-completions", "tcsh"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("unknown shell \"tcsh\""), "{err}");
}
