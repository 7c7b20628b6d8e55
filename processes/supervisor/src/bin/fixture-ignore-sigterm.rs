//! Test fixture: publishes heartbeats and ignores SIGTERM, so only SIGKILL stops it.
#![forbid(unsafe_code)]
fn main() -> std::process::ExitCode {
    let behaviour = supervisor::fixture::Behaviour {
        ignore_sigterm: true,
        ..Default::default()
    };
    supervisor::fixture::heartbeat_process("fixture-ignore-sigterm", behaviour)
}
