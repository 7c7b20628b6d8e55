//! Test fixture: publishes heartbeats for one second, then keeps running silently (hung).
#![forbid(unsafe_code)]
fn main() -> std::process::ExitCode {
    let behaviour = supervisor::fixture::Behaviour {
        beats_for: Some(std::time::Duration::from_secs(1)),
        ..Default::default()
    };
    supervisor::fixture::heartbeat_process("fixture-stop-heartbeats", behaviour)
}
