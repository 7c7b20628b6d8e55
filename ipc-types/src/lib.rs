//! Fixed-layout samples of every topic of the pipeline (DESIGN.md section 3).
//!
//! One module per topic. Each defines the `#[repr(C)]`, [`ZeroCopySend`] payload, implements
//! [`Topic`] (service name, QoS, header access, `validate()`), and asserts its size and
//! alignment at compile time, so that a layout change is a deliberate, versioned act: bump the
//! `/vN` of the type name whenever the layout changes, and mixed versions refuse to connect.
//!
//! Layout rules: fixed capacity only (`MAX_*` constants), no pointers, units in field names, and
//! enumerations stored as their `u8` code with a typed accessor. Storing the code rather than the
//! enum means a corrupt or foreign publisher can never make a subscriber read an invalid enum
//! value; `validate()` rejects unknown codes with a reason instead. Every field is an integer, a
//! float or an array of them, and the layouts have no padding; both are proven at compile time
//! by zerocopy's derives, so every bit pattern (all zeros included) is a valid value of every
//! payload: that is what [`loan_zeroed`] relies on to build large samples in place, and what
//! lets a sample be recorded and read back as its bytes ([`Topic::bytes`]).
//!
//! This crate depends on iceoryx2 and zerocopy only, and is the only crate allowed `unsafe` (one
//! block, in [`loan_zeroed`]).

mod header;
mod text;
pub mod topics;
mod validate;

use core::mem::MaybeUninit;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use zerocopy::{FromBytes, FromZeros, Immutable, IntoBytes, KnownLayout};

pub use header::{Header, MAX_TRACE, Stage, TraceEvent, TraceStamp};
pub use text::{FixedText, text_from_bytes};
pub use topics::*;
pub use validate::{COVARIANCE_TOLERANCE, Invalid, check_covariance, check_finite};

/// Per-topic quality of service: the iceoryx2 service settings, defined once here and used by
/// every publisher and subscriber (and by `robotctl`), so that all ports of a topic agree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a late-joining subscriber receives on connect.
    pub history: usize,
    /// Samples buffered per subscriber; the oldest is overwritten when full (safe overflow).
    pub subscriber_buffer: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Samples a publisher may hold on loan at once.
    pub max_loans: usize,
}

/// The period of the control loop's topics (DESIGN.md sections 3 and 4): `lidar/scan`,
/// `odometry`, `scan/sectors`, `door/estimate` and `motor/command` at 10 Hz.
pub const CONTROL_PERIOD_NS: u64 = 100_000_000;

impl Qos {
    /// The default for a 10 Hz stream: the newest sample matters, a little slack for bursts.
    /// Subscriber capacity leaves room for the pipeline, `robotctl echo`, recorders and the
    /// profiler at once.
    pub const STREAM: Qos = Qos {
        history: 1,
        subscriber_buffer: 4,
        max_publishers: 2,
        max_subscribers: 16,
        max_loans: 2,
    };
}

/// A topic: one payload type, one service name, one QoS.
///
/// The layout traits are derived (`zerocopy`), which proves at compile time that the type has
/// no padding and that every bit pattern, all zeros included, is a valid value: a sample is
/// exactly its bytes ([`Topic::bytes`], [`Topic::boxed_from_bytes`]).
pub trait Topic:
    ZeroCopySend + FromBytes + IntoBytes + Immutable + KnownLayout + core::fmt::Debug + Sized + 'static
{
    /// The service name below the namespace, e.g. `lidar/scan` (full name `robot/lidar/scan`).
    const SERVICE: &'static str;
    const QOS: Qos;
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
    /// Checks the sample before use: NaN, infinities, out-of-range counts, unknown enum codes,
    /// covariances that are not symmetric positive semi-definite.
    fn validate(&self) -> Result<(), Invalid>;

    /// The sample as the bytes it is in shared memory.
    fn bytes(&self) -> &[u8] {
        IntoBytes::as_bytes(self)
    }

    /// An all-zero sample on the heap, as a publisher's loan hands it out: large samples (a
    /// [`TrinocularFrame`] is 900 KiB) are never built on the stack.
    fn boxed_zeroed() -> Box<Self> {
        // The allocation of a type this size cannot fail but by running out of memory, which
        // aborts anyway.
        match Self::new_box_zeroed() {
            Ok(b) => b,
            Err(_) => std::alloc::handle_alloc_error(std::alloc::Layout::new::<Self>()),
        }
    }

    /// Sets every byte to zero, as a publisher's loan starts.
    fn clear(&mut self) {
        self.as_mut_bytes().fill(0);
    }

    /// The sample whose bytes are `bytes` (as [`Topic::bytes`] gave them), on the heap; `None`
    /// when their length is not the type's size. Not validated: call [`Topic::validate`].
    fn boxed_from_bytes(bytes: &[u8]) -> Option<Box<Self>> {
        if bytes.len() != core::mem::size_of::<Self>() {
            return None;
        }
        let mut b = Self::boxed_zeroed();
        b.as_mut_bytes().copy_from_slice(bytes);
        Some(b)
    }
}

/// Initialises a loaned sample to all zeros in place and hands it out ready to fill.
///
/// This is how large samples (a [`TrinocularFrame`] is 900 KiB) are written straight into shared
/// memory without ever being built on the stack.
pub fn loan_zeroed<S, T, H>(mut uninit: SampleMutUninit<S, MaybeUninit<T>, H>) -> SampleMut<S, T, H>
where
    S: iceoryx2::service::Service,
    T: FromZeros + core::fmt::Debug + ZeroCopySend,
    H: core::fmt::Debug + ZeroCopySend,
{
    // SAFETY: `T: FromZeros` (derived, so checked by zerocopy) guarantees that zero bytes are a
    // valid `T`, and `payload_mut` points to properly aligned, exclusively loaned memory of
    // `size_of::<T>()` bytes.
    #[allow(unsafe_code)]
    unsafe {
        uninit.payload_mut().as_mut_ptr().write_bytes(0, 1);
        uninit.assume_init()
    }
}

/// The full service name of a topic in a namespace.
pub fn service_name(namespace: &str, service: &str) -> String {
    format!("{namespace}/{service}")
}

/// Every topic's service name, for tools that must know them all (robotctl, the supervisor).
pub const ALL_SERVICES: [&str; 12] = [
    LidarScan::SERVICE,
    Odometry::SERVICE,
    TrinocularFrame::SERVICE,
    DoorObservation::SERVICE,
    SectorScan::SERVICE,
    PlanarScan::SERVICE,
    DoorEstimate::SERVICE,
    MotorCommand::SERVICE,
    AppliedCommand::SERVICE,
    Heartbeat::SERVICE,
    GroundTruth::SERVICE,
    GrabbedFrame::SERVICE,
];
