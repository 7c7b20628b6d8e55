//! Test fixture: exits as soon as it starts, with code 1 or the code given as its argument.
#![forbid(unsafe_code)]
fn main() -> std::process::ExitCode {
    let code = std::env::args()
        .nth(1)
        .and_then(|c| c.parse::<u8>().ok())
        .unwrap_or(1);
    eprintln!("fixture-crash-at-once: crashing on purpose (exit {code})");
    std::process::ExitCode::from(code)
}
