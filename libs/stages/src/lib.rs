//! Every pipeline stage as a step type (DESIGN.md section 2, "one robot").
//!
//! A stage decides here and only here. Each step type is built from its validated config,
//! takes the ipc-types samples it reads (with the time the process received them: no clock is
//! read inside) and gives the samples it publishes, which the caller writes in place into a
//! loaned shared-memory sample (`fill`). The processes wrap one step type each in ports, a
//! WaitSet, deadlines, a heartbeat and a state file; `robotctl experiment` calls the same step
//! types on simulated time, in the pipeline's order and at its rates; the equivalence test
//! (`tests/tests/one_robot.rs`) feeds each stage's recorded inputs through its step type and
//! gets the bytes the live process published. No IPC, no I/O, no clock.
//!
//! | module | process | reads | writes |
//! |---|---|---|---|
//! | [`lidar_stream`] | lidar-stream | SCIP 2.0 bytes | `lidar/scan` (10 Hz) |
//! | [`motor_command`] | motor-command | `motor/command`, P2OS status packets | `odometry` (10 Hz), `motor/applied`, velocities |
//! | [`camera_capture`] | camera-capture | `sim/frame_grabber` | `camera/trinocular` (1 Hz) |
//! | [`door_vision`] | door-vision | `camera/trinocular` | `door/vision` (per frame) |
//! | [`scan_correction`] | scan-correction | `lidar/scan`, `odometry` | `scan/sectors` (10 Hz), `scan/planar` (1 Hz) |
//! | [`door_relocation`] | door-relocation | `odometry`, `scan/planar`, `door/vision` | `door/estimate` (10 Hz) |
//! | [`navigator`] | navigator | `scan/sectors`, `door/estimate`, `odometry`, `door/vision` | `motor/command` (10 Hz) |
//!
//! Each module's config (`deploy/config/<process>.toml`) lives with its step type, so the
//! processes and the harness read the same files; [`ConfigError`] is their one error shape.
//! A missed deadline is the caller's to detect (it owns the clock); what a stage does about
//! it is here (the navigator's [`navigator::Pilot::on_missed_deadline`]).
#![forbid(unsafe_code)]

pub mod camera_capture;
mod config;
pub mod door_relocation;
pub mod door_vision;
pub mod lidar_stream;
pub mod motor_command;
pub mod navigator;
pub mod odometry;
pub mod poses;
pub mod scan_correction;

pub use config::ConfigError;
