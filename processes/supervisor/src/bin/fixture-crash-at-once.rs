//! Test fixture: exits with code 1 as soon as it starts.
#![forbid(unsafe_code)]
fn main() -> std::process::ExitCode {
    eprintln!("fixture-crash-at-once: crashing on purpose");
    std::process::ExitCode::FAILURE
}
