//! Log formats as a deployed process writes them: the error a process stops with comes in the
//! format chosen by `--log-format`, and `journald` sends native journal entries (a level as
//! `PRIORITY`, fields as fields) or, with no journal, says so and writes JSON to stderr. A
//! process whose stderr closes (its reader went away) or fills (nobody reads it) keeps running.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::io::{BufRead as _, BufReader};
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const JOURNAL_SOCKET: &str = "/run/systemd/journal/socket";

/// navigator with a config it refuses: it stops at once with exit 2.
fn refused(format: &str) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("navigator.toml");
    std::fs::write(&bad, "[nav]\nv_max_mps = -1\n").unwrap();
    Command::new(common::bin_dir().join("navigator"))
        .args([
            "--namespace",
            "t-e2e-logging",
            "--log-format",
            format,
            "--config",
        ])
        .arg(&bad)
        .output()
        .unwrap()
}

fn json_lines(stderr: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stderr)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

#[test]
fn a_fatal_error_is_logged_in_the_chosen_format() {
    let text = refused("text");
    assert_eq!(text.status.code(), Some(2));
    let line = String::from_utf8_lossy(&text.stderr);
    assert!(
        line.starts_with("navigator: ") && line.contains("v_max_mps"),
        "{line}"
    );

    let json = refused("json");
    assert_eq!(json.status.code(), Some(2));
    let lines = json_lines(&json.stderr);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert_eq!(lines[0]["level"], "ERROR");
    assert_eq!(lines[0]["process"], "navigator");
    assert!(lines[0]["message"].as_str().unwrap().contains("v_max_mps"));
}

#[test]
fn journald_entries_carry_the_level_and_fields_or_fall_back_to_json() {
    if Path::new(JOURNAL_SOCKET).exists() {
        // A real journal: the entry goes there; nothing is on stderr.
        let out = refused("journald");
        assert_eq!(out.status.code(), Some(2));
        assert!(
            out.stderr.is_empty(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        eprintln!("a journal runs here: the entries went to it (not read back)");
        return;
    }
    // No journal: the fallback says so, in JSON, then logs the error in JSON.
    let out = refused("journald");
    assert_eq!(out.status.code(), Some(2));
    let lines = json_lines(&out.stderr);
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert_eq!(lines[0]["level"], "WARN");
    assert!(
        lines[0]["message"]
            .as_str()
            .unwrap()
            .contains("journald is not reachable")
    );
    assert_eq!(lines[1]["level"], "ERROR");

    // A stand-in journal on the well-known socket, if this machine lets the test create it.
    let dir = Path::new(JOURNAL_SOCKET).parent().unwrap();
    let made = (!dir.exists()).then(|| dir.parent().unwrap().exists());
    let journal = std::fs::create_dir_all(dir)
        .ok()
        .and_then(|()| UnixDatagram::bind(JOURNAL_SOCKET).ok());
    let Some(journal) = journal else {
        eprintln!("SKIPPED the journal entries: cannot create {JOURNAL_SOCKET}");
        return;
    };
    journal
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let out = refused("journald");
    let _ = std::fs::remove_file(JOURNAL_SOCKET);
    match made {
        Some(true) => drop(std::fs::remove_dir(dir)),
        Some(false) => drop(std::fs::remove_dir_all(dir.parent().unwrap())),
        None => {}
    }
    assert_eq!(out.status.code(), Some(2));
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The layer's probe is an empty datagram; the entry follows.
    let mut buf = vec![0u8; 64 * 1024];
    let entry = loop {
        let n = journal.recv(&mut buf).expect("a journal entry");
        if n > 0 {
            break fields(&buf[..n]);
        }
    };
    let field = |k: &str| {
        entry
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.as_str())
    };
    assert_eq!(field("PRIORITY"), Some("3"), "{entry:?}");
    assert_eq!(field("SYSLOG_IDENTIFIER"), Some("navigator"), "{entry:?}");
    assert_eq!(field("F_PROCESS"), Some("navigator"), "{entry:?}");
    assert!(
        field("MESSAGE").unwrap().contains("`v_max_mps` is -1"),
        "{entry:?}"
    );
}

/// The fields of one entry in journald's native protocol: `KEY=value\n`, or `KEY\n`, a
/// little-endian u64 length, the value and `\n`.
fn fields(mut d: &[u8]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    while let Some(nl) = d.iter().position(|&b| b == b'\n') {
        let line = &d[..nl];
        if let Some(eq) = line.iter().position(|&b| b == b'=') {
            let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
            out.push((text(&line[..eq]), text(&line[eq + 1..])));
            d = &d[nl + 1..];
        } else {
            let len = u64::from_le_bytes(d[nl + 1..nl + 9].try_into().unwrap()) as usize;
            let value = &d[nl + 9..nl + 9 + len];
            out.push((
                String::from_utf8_lossy(line).into_owned(),
                String::from_utf8_lossy(value).into_owned(),
            ));
            d = &d[nl + 9 + len + 1..];
        }
    }
    out
}

/// Spawns navigator (`RUST_LOG=debug`) in a namespace of its own with `stderr`, hands the
/// child to `spawned`, then counts its heartbeats from 1 s to 3 s after that: a process that
/// logs into a pipe nobody reads, or a closed one, must keep its loop (and its heartbeat) going.
fn beats_with_stderr(
    name: &str,
    stderr: Stdio,
    spawned: impl FnOnce(&mut std::process::Child),
) -> usize {
    use ipc_types::Heartbeat;
    let ns = runtime::Namespace::new(&common::unique_ns(name)).unwrap();
    let ctx = runtime::Context::new(
        ns.clone(),
        "e2e-observer",
        None,
        runtime::Shutdown::manual(),
    )
    .unwrap();
    let beats = runtime::Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let state = tempfile::tempdir().unwrap();
    let mut child = Command::new(common::bin_dir().join("navigator"))
        .args(["--namespace", ns.as_str()])
        .env("ROBOT_STATE_DIR", state.path())
        .env("RUST_LOG", "debug")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    spawned(&mut child);
    let since = Instant::now();
    let mut beats_after = 0;
    while since.elapsed() < Duration::from_secs(3) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "{name}: navigator died with its stderr"
        );
        while let Some(b) = beats.receive().unwrap() {
            if b.payload().process_name() == "navigator" && since.elapsed() > Duration::from_secs(1)
            {
                beats_after += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    common::signal(child.id(), nix::sys::signal::Signal::SIGTERM);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0), "{name}: {status:?}");
    beats_after
}

/// The reader of a process's stderr goes away (`navigator 2>&1 | head -1`): the process keeps
/// running and beating, and still stops cleanly on SIGTERM.
#[test]
fn a_closed_stderr_does_not_stop_a_process() {
    let beats = beats_with_stderr("closed-stderr", Stdio::piped(), |child| {
        let mut err = BufReader::new(child.stderr.take().unwrap());
        let mut first = String::new();
        err.read_line(&mut first).unwrap();
        drop(err); // the reader goes away; every later log line fails with EPIPE
    });
    assert!(beats > 5, "{beats} heartbeats after the stderr closed");
}

/// Nobody reads a process's stderr (a stalled log reader): a pipe of one page, full before the
/// process starts, so its very first log line could not be written. Its loop goes on, the
/// lines are dropped, and it still stops cleanly on SIGTERM.
#[test]
fn a_full_stderr_does_not_block_a_process() {
    use nix::fcntl::{FcntlArg, fcntl};
    let (read_end, write_end) = nix::unistd::pipe().unwrap();
    let size = fcntl(&write_end, FcntlArg::F_SETPIPE_SZ(4096)).unwrap();
    let size = usize::try_from(size).unwrap();
    // Exactly the capacity: this write does not block, and the pipe is then full.
    nix::unistd::write(&write_end, &vec![b'#'; size]).unwrap();
    let beats = beats_with_stderr("full-stderr", Stdio::from(write_end), |_| {});
    let mut held = Vec::new();
    std::io::Read::read_to_end(&mut std::fs::File::from(read_end), &mut held).unwrap();
    assert_eq!(held.len(), size, "the pipe was full throughout");
    assert!(beats > 5, "{beats} heartbeats while the stderr was full");
}
