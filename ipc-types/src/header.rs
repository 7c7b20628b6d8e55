use crate::validate::Invalid;
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Trace capacity: the longest chain is laser -> scan-correction -> navigator -> motor-command,
/// two stamps per stage (8), with room for the relocation branch and future stages.
pub const MAX_TRACE: usize = 16;

/// The pipeline stage that wrote a trace stamp.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    LidarStream = 1,
    ScanCorrection = 2,
    Navigator = 3,
    MotorCommand = 4,
    DoorRelocation = 5,
    DoorVision = 6,
    CameraCapture = 7,
    RobotSim = 8,
}

impl Stage {
    pub const ALL: [Stage; 8] = [
        Stage::LidarStream,
        Stage::ScanCorrection,
        Stage::Navigator,
        Stage::MotorCommand,
        Stage::DoorRelocation,
        Stage::DoorVision,
        Stage::CameraCapture,
        Stage::RobotSim,
    ];

    pub fn from_code(code: u8) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| *s as u8 == code)
    }

    /// The process name of the stage.
    pub fn name(self) -> &'static str {
        match self {
            Stage::LidarStream => "lidar-stream",
            Stage::ScanCorrection => "scan-correction",
            Stage::Navigator => "navigator",
            Stage::MotorCommand => "motor-command",
            Stage::DoorRelocation => "door-relocation",
            Stage::DoorVision => "door-vision",
            Stage::CameraCapture => "camera-capture",
            Stage::RobotSim => "robot-sim",
        }
    }
}

/// What happened at a stamp.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceEvent {
    /// The data was acquired (last byte of a scan read from the device).
    Acquired = 1,
    /// The stage took the triggering sample from its subscriber.
    Received = 2,
    /// The stage sent its output sample.
    Published = 3,
    /// The output left the process to a device (serial write completed).
    Written = 4,
}

impl TraceEvent {
    pub fn from_code(code: u8) -> Option<TraceEvent> {
        [
            TraceEvent::Acquired,
            TraceEvent::Received,
            TraceEvent::Published,
            TraceEvent::Written,
        ]
        .into_iter()
        .find(|e| *e as u8 == code)
    }

    pub fn name(self) -> &'static str {
        match self {
            TraceEvent::Acquired => "acquired",
            TraceEvent::Received => "received",
            TraceEvent::Published => "published",
            TraceEvent::Written => "written",
        }
    }
}

/// One (stage, event, time) stamp. `t_ns` is `CLOCK_MONOTONIC`.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
pub struct TraceStamp {
    pub t_ns: u64,
    /// A [`Stage`] code.
    pub stage: u8,
    /// A [`TraceEvent`] code.
    pub event: u8,
    pub _reserved: [u8; 6],
}

/// The header every sample starts with.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
pub struct Header {
    /// Per publisher, increasing by one per sample; continues after a restart.
    pub seq: u64,
    /// When the data this sample describes was acquired (`CLOCK_MONOTONIC` ns).
    pub stamp_ns: u64,
    /// Stamps in use in `trace`.
    pub trace_len: u32,
    /// Stamps that did not fit (a longer chain than [`MAX_TRACE`]); the profiler reports them.
    pub trace_dropped: u32,
    pub trace: [TraceStamp; MAX_TRACE],
}

impl Header {
    /// The stamps in use.
    pub fn stamps(&self) -> &[TraceStamp] {
        &self.trace[..(self.trace_len as usize).min(MAX_TRACE)]
    }

    /// Appends a stamp; a full trace counts the drop instead of overwriting the chain.
    pub fn stamp(&mut self, stage: Stage, event: TraceEvent, t_ns: u64) {
        let n = self.trace_len as usize;
        if n < MAX_TRACE {
            self.trace[n] = TraceStamp {
                t_ns,
                stage: stage as u8,
                event: event as u8,
                _reserved: [0; 6],
            };
            self.trace_len += 1;
        } else {
            self.trace_dropped = self.trace_dropped.saturating_add(1);
        }
    }

    /// Starts this header's trace as a copy of the trigger's, so the chain is carried on.
    pub fn continue_trace(&mut self, trigger: &Header) {
        self.trace = trigger.trace;
        self.trace_len = trigger.trace_len.min(MAX_TRACE as u32);
        self.trace_dropped = trigger.trace_dropped;
    }

    /// The time of the first stamp of `stage` with `event`, if any.
    pub fn find(&self, stage: Stage, event: TraceEvent) -> Option<u64> {
        self.stamps()
            .iter()
            .find(|s| s.stage == stage as u8 && s.event == event as u8)
            .map(|s| s.t_ns)
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        if self.trace_len as usize > MAX_TRACE {
            return Err(Invalid::new("header.trace_len", "exceeds MAX_TRACE"));
        }
        for s in self.stamps() {
            if Stage::from_code(s.stage).is_none() {
                return Err(Invalid::new("header.trace.stage", "unknown stage code"));
            }
            if TraceEvent::from_code(s.event).is_none() {
                return Err(Invalid::new("header.trace.event", "unknown event code"));
            }
        }
        Ok(())
    }
}

const _: () = assert!(core::mem::size_of::<TraceStamp>() == 16);
const _: () = assert!(core::mem::size_of::<Header>() == 24 + 16 * MAX_TRACE);
const _: () = assert!(core::mem::align_of::<Header>() == 8);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_carries_the_chain_and_counts_overflow() {
        let mut a = Header::default();
        a.stamp(Stage::LidarStream, TraceEvent::Acquired, 10);
        a.stamp(Stage::LidarStream, TraceEvent::Published, 20);
        let mut b = Header::default();
        b.continue_trace(&a);
        b.stamp(Stage::ScanCorrection, TraceEvent::Received, 30);
        assert_eq!(b.stamps().len(), 3);
        assert_eq!(b.find(Stage::LidarStream, TraceEvent::Acquired), Some(10));
        assert_eq!(
            b.find(Stage::ScanCorrection, TraceEvent::Received),
            Some(30)
        );
        assert_eq!(b.find(Stage::Navigator, TraceEvent::Received), None);
        for i in 0..20 {
            b.stamp(Stage::Navigator, TraceEvent::Received, 40 + i);
        }
        assert_eq!(b.stamps().len(), MAX_TRACE);
        assert_eq!(b.trace_dropped, 20 - (MAX_TRACE as u32 - 3));
        assert!(b.validate().is_ok());
    }

    #[test]
    fn unknown_codes_are_rejected() {
        let mut h = Header::default();
        h.stamp(Stage::Navigator, TraceEvent::Published, 1);
        h.trace[0].stage = 200;
        assert_eq!(h.validate().unwrap_err().field, "header.trace.stage");
        h.trace[0].stage = Stage::Navigator as u8;
        h.trace[0].event = 0;
        assert_eq!(h.validate().unwrap_err().field, "header.trace.event");
        h.trace_len = 99;
        assert!(h.validate().is_err());
    }

    #[test]
    fn stage_codes_round_trip() {
        for s in Stage::ALL {
            assert_eq!(Stage::from_code(s as u8), Some(s));
        }
        assert_eq!(Stage::from_code(0), None);
    }
}
