use super::{Header, Qos};
use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// What motor-command actually wrote to the base, published after each serial write that
/// follows a new command or a deadman stop (10 Hz while the navigator runs).
///
/// It closes the trace of the control loop: the header continues the trace of the command
/// that was obeyed (laser read -> ... -> navigator published), plus motor-command's
/// `received` (the command taken from its subscriber) and `written` (the `VEL`/`RVEL` bytes
/// handed to the serial port) stamps, then its `published` stamp. The profiler
/// (`robotctl latency`) reconstructs every stage and hop from it; nothing in the pipeline
/// subscribes.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::AppliedCommand/v1")]
pub struct AppliedCommand {
    pub header: Header,
    /// Forward velocity sent to the base (after clamping), zero on a deadman stop.
    pub v_mps: f64,
    /// Angular velocity sent to the base (after clamping), zero on a deadman stop.
    pub w_radps: f64,
    /// 1 when this write is the deadman stop of an expired command (the trace is then the
    /// expired command's), 0 when it obeys the command of the trace.
    pub deadman: u8,
    pub _reserved: [u8; 7],
}

const _: () = assert!(core::mem::size_of::<AppliedCommand>() == 280 + 24);
const _: () = assert!(core::mem::align_of::<AppliedCommand>() == 8);

topic!(
    AppliedCommand,
    "motor/applied",
    Qos {
        // The profiler wants every sample, not only the newest.
        subscriber_buffer: 16,
        ..Qos::STREAM
    }
);

impl AppliedCommand {
    /// True when this write stopped the base because the command expired.
    pub fn is_deadman_stop(&self) -> bool {
        self.deadman == 1
    }

    fn check(&self) -> Result<(), Invalid> {
        check_finite("velocity", &[self.v_mps, self.w_radps])?;
        match self.deadman {
            0 => Ok(()),
            1 if self.v_mps == 0.0 && self.w_radps == 0.0 => Ok(()),
            1 => Err(Invalid::new(
                "deadman",
                "deadman stop with a non-zero velocity",
            )),
            _ => Err(Invalid::new("deadman", "flag is neither 0 nor 1")),
        }
    }
}
