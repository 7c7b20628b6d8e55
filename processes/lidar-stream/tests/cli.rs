//! The command-line contract of `lidar-stream` (DESIGN.md section 8): `--check-config` accepts the
//! deploy config of this process and prints the effective config; a bad config or bad
//! arguments give one line naming the reason on stderr and a non-zero exit.

const BIN: &str = env!("CARGO_BIN_EXE_lidar-stream");

#[test]
fn check_config_accepts_the_deploy_file() {
    testkit::check_config_accepts_the_deploy_file::<lidar_stream::Config>(BIN, "lidar-stream.toml");
}

#[test]
fn bad_config_is_one_line_naming_the_file_and_the_key() {
    testkit::bad_config_is_one_line(BIN, "retry_max_ms = 5000\n", &["bad.toml", "retry_max_ms"]);
    testkit::bad_config_is_one_line(BIN, "no_such_key = 1\n", &["unknown field"]);
}

#[test]
fn bad_arguments_are_one_line_and_non_zero() {
    testkit::bad_arguments_are_one_line(
        BIN,
        "lidar-stream",
        &[
            &[],
            &["--port"],
            &["--port", "/dev/null", "--namespace", "a/b"],
            &["--bogus"],
        ],
    );
}
