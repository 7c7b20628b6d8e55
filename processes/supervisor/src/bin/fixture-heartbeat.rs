//! Test fixture: a well-behaved process (heartbeats at 10 Hz, exits 0 on SIGTERM).
#![forbid(unsafe_code)]
fn main() -> std::process::ExitCode {
    supervisor::fixture::heartbeat_process("fixture-heartbeat", Default::default())
}
