//! Wire codecs for the two serial devices of the robot: the Hokuyo laser (SCIP 2.0) and the
//! Pioneer base (P2OS / ARCOS).
//!
//! Both ends of each link live here, so that the drivers (`lidar-stream`, `motor-command`) and
//! the simulated devices of `robot-sim` (state machines in `libs/sim`) speak through the same,
//! tested byte layout (DESIGN.md sections 1 and 8):
//!
//! - [`scip`]: host side [`scip::encode_command`] and the incremental [`scip::ReplyDecoder`]
//!   (status, `VV`/`PP`/`II`, `TM1`, `MD`/`MS`/`GD`/`GS` scans); device side
//!   [`scip::CommandDecoder`] and reply encoders ([`scip::device`]), including the `MD`
//!   stream helper [`scip::ContinuousScan`].
//! - [`p2os`]: host side [`p2os::Command::encode`] and [`p2os::HostDecoder`] (standard SIPs,
//!   SYNC echoes, the SYNC2 robot identity); device side [`p2os::CommandDecoder`],
//!   [`p2os::StandardSip::encode`] and the SYNC reply encoders.
//!
//! Pure: bytes in, values out. No I/O, no clock, no threads; the caller owns the port and the
//! time. The decoders never panic on any input, keep bounded buffers, report corrupt frames as
//! errors (the driver counts and drops them) and resynchronise on the next valid frame.
//! Scans whose line sums fail are never returned as data.
//!
//! No topics: the drivers publish what they decode (`lidar/scan` at 10 Hz from `MD` frames,
//! `odometry` at 10 Hz from SIPs, which ARCOS sends every 100 ms). The decoders have no notion
//! of time, so a missed deadline is the caller's to detect: nothing is emitted until a complete
//! frame verifies. Timestamps inside frames (the SCIP 24-bit millisecond counter) are returned
//! raw; [`scip::timestamp_delta_ms`] unwraps differences.
//!
//! Residual risks that no codec can remove, documented where they apply: the SCIP echo line
//! and text values carry no (or only a 6-bit) sum, and the P2OS 16-bit checksum lets a false
//! frame pass with a chance of about 2^-16.
#![forbid(unsafe_code)]

pub mod p2os;
pub mod scip;
