//! Test fixture: starts, then hangs forever without a single heartbeat.
#![forbid(unsafe_code)]
fn main() {
    eprintln!("fixture-hang-after-start: hanging on purpose");
    loop {
        std::thread::sleep(std::time::Duration::from_secs(3600));
    }
}
