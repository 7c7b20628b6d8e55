//! The newest images of each camera, and the triplet made of them (pure bookkeeping: no device,
//! no clock).
//!
//! Each camera keeps a small ring of its latest images. A capture thread converts a frame into
//! its own scratch image and then [`Rings::push`]es it: the scratch and the ring's oldest slot
//! swap their buffers, so nothing is allocated or copied while the lock is held. A frame grabber
//! pushes its three channels at once, with one stamp; three cameras push one each.
//!
//! [`Rings::newest`] picks, among the images held, the triplet with the latest exposure whose
//! three stamps lie within `max_skew_ns` of each other, taking for each of the two other cameras
//! the image nearest in time to the reference one. A triplet is given out once: only a triplet
//! newer than the last one given ([`Rings::mark_published`]) counts.

use super::NoFrame;
use ipc_types::{
    CAMERAS, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH, Stage, TraceEvent, TrinocularFrame,
};

/// One held image.
#[derive(Debug)]
pub struct Slot {
    /// The exposure time on the robot clock (`CLOCK_MONOTONIC` ns).
    pub stamp_ns: u64,
    /// When the image left the driver (robot clock).
    pub dequeued_ns: u64,
    pub image: Box<[u8; IMAGE_PIXELS]>,
    filled: bool,
}

/// A blank image, for a ring slot or a capture thread's scratch.
pub fn blank() -> Box<[u8; IMAGE_PIXELS]> {
    Box::new([0; IMAGE_PIXELS])
}

#[derive(Debug)]
struct Ring {
    slots: Vec<Slot>,
    next: usize,
}

impl Ring {
    fn new(depth: usize) -> Ring {
        Ring {
            slots: (0..depth.max(1))
                .map(|_| Slot {
                    stamp_ns: 0,
                    dequeued_ns: 0,
                    image: blank(),
                    filled: false,
                })
                .collect(),
            next: 0,
        }
    }

    fn held(&self) -> impl Iterator<Item = &Slot> {
        self.slots.iter().filter(|s| s.filled)
    }

    fn nearest(&self, stamp_ns: u64) -> Option<&Slot> {
        self.held().min_by_key(|s| s.stamp_ns.abs_diff(stamp_ns))
    }
}

/// The three cameras' rings (see the module documentation).
#[derive(Debug)]
pub struct Rings {
    rings: [Ring; CAMERAS],
    max_skew_ns: u64,
    published_ns: Option<u64>,
}

/// A triplet: one slot per camera, camera 0 first.
pub type Triplet<'a> = [&'a Slot; CAMERAS];

impl Rings {
    /// Rings of `depth` images per camera.
    pub fn new(depth: usize, max_skew_ns: u64) -> Rings {
        Rings {
            rings: std::array::from_fn(|_| Ring::new(depth)),
            max_skew_ns,
            published_ns: None,
        }
    }

    /// Takes camera `cam`'s new image from `scratch`, which gets the buffer of the oldest image
    /// in return. A camera that is not one of the three is ignored.
    pub fn push(
        &mut self,
        cam: usize,
        stamp_ns: u64,
        dequeued_ns: u64,
        scratch: &mut Box<[u8; IMAGE_PIXELS]>,
    ) {
        let Some(ring) = self.rings.get_mut(cam) else {
            return;
        };
        let i = ring.next;
        ring.next = (i + 1) % ring.slots.len();
        let slot = &mut ring.slots[i];
        std::mem::swap(&mut slot.image, scratch);
        slot.stamp_ns = stamp_ns;
        slot.dequeued_ns = dequeued_ns;
        slot.filled = true;
    }

    /// Forgets camera `cam`'s images (its device went away: what it held is no longer current).
    pub fn clear(&mut self, cam: usize) {
        if let Some(ring) = self.rings.get_mut(cam) {
            ring.slots.iter_mut().for_each(|s| s.filled = false);
        }
    }

    /// The newest triplet within the skew not yet given out (see the module documentation).
    pub fn newest(&self) -> Option<Triplet<'_>> {
        let [r0, r1, r2] = &self.rings;
        r0.held()
            .filter_map(|a| {
                let (b, c) = (r1.nearest(a.stamp_ns)?, r2.nearest(a.stamp_ns)?);
                let stamps = [a.stamp_ns, b.stamp_ns, c.stamp_ns];
                let (lo, hi) = (stamps.iter().min()?, stamps.iter().max()?);
                (hi - lo <= self.max_skew_ns).then_some([a, b, c])
            })
            .filter(|t| self.published_ns.is_none_or(|p| exposure_ns(t) > p))
            .max_by_key(exposure_ns)
    }

    /// Records that the triplet exposed at `exposure_ns` was given out.
    pub fn mark_published(&mut self, exposure_ns: u64) {
        self.published_ns = Some(exposure_ns);
    }
}

/// The triplet to publish at a tick at `now_ns`: the newest not yet published, unless it is
/// older than `max_age_ns`.
pub fn due(rings: &Rings, now_ns: u64, max_age_ns: u64) -> Result<Triplet<'_>, NoFrame> {
    let t = rings.newest().ok_or(NoFrame::NotNew)?;
    if now_ns.saturating_sub(exposure_ns(&t)) > max_age_ns {
        return Err(NoFrame::Stale);
    }
    Ok(t)
}

/// Writes a triplet into a (zeroed) `camera/trinocular` sample: the images, the exposure time
/// as `stamp_ns` and this stage's `acquired` stamp, and as its `received` stamp the time the
/// last of the three left its driver.
pub fn fill(t: &Triplet<'_>, frame_index: u64, f: &mut TrinocularFrame) {
    let exposure = exposure_ns(t);
    let received = t.iter().map(|s| s.dequeued_ns).max().unwrap_or(exposure);
    for (slot, image) in t.iter().zip(f.image.iter_mut()) {
        image.copy_from_slice(&slot.image[..]);
    }
    f.header
        .stamp(Stage::CameraCapture, TraceEvent::Acquired, exposure);
    f.header
        .stamp(Stage::CameraCapture, TraceEvent::Received, received);
    f.header.stamp_ns = exposure;
    f.width = IMAGE_WIDTH as u32;
    f.height = IMAGE_HEIGHT as u32;
    f.frame_index = frame_index;
}

/// A triplet's exposure time: the mean of its three stamps.
pub fn exposure_ns(t: &Triplet<'_>) -> u64 {
    (t.iter().map(|s| u128::from(s.stamp_ns)).sum::<u128>() / CAMERAS as u128) as u64
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;
    use ipc_types::Topic as _;

    const MS: u64 = 1_000_000;

    /// Pushes an image whose first pixel names it, and returns what the scratch got back.
    fn push(r: &mut Rings, cam: usize, stamp_ms: u64, mark: u8) -> u8 {
        let mut scratch = blank();
        scratch[0] = mark;
        r.push(cam, stamp_ms * MS, stamp_ms * MS + 5 * MS, &mut scratch);
        scratch[0]
    }

    fn marks(t: Triplet<'_>) -> [u8; 3] {
        t.map(|s| s.image[0])
    }

    #[test]
    fn a_grabber_frame_is_a_triplet_at_once_and_is_given_out_once() {
        let mut r = Rings::new(2, 0);
        assert!(r.newest().is_none());
        for cam in 0..3 {
            push(&mut r, cam, 100, 10 + cam as u8);
        }
        let t = r.newest().unwrap();
        assert_eq!((marks(t), exposure_ns(&t)), ([10, 11, 12], 100 * MS));
        assert_eq!(t[0].dequeued_ns, 105 * MS);
        r.mark_published(100 * MS);
        assert!(r.newest().is_none());
        for cam in 0..3 {
            push(&mut r, cam, 133, 20 + cam as u8);
        }
        assert_eq!(marks(r.newest().unwrap()), [20, 21, 22]);
    }

    #[test]
    fn free_running_cameras_pair_by_nearest_stamp_within_the_skew() {
        let mut r = Rings::new(4, 15 * MS);
        // camera 0 at 0, 33, 66 ms; camera 1 late by 4 ms; camera 2 late by 25 ms
        for (k, t) in [0u64, 33, 66].into_iter().enumerate() {
            push(&mut r, 0, t, k as u8);
            push(&mut r, 1, t + 4, 10 + k as u8);
            push(&mut r, 2, t + 25, 20 + k as u8);
        }
        // 66 pairs with camera 2's 58 (8 ms early) rather than its 91
        let t = r.newest().unwrap();
        assert_eq!(marks(t), [2, 12, 21]);
        assert_eq!(exposure_ns(&t), (66 + 70 + 58) * MS / 3);
        // with a tight skew nothing matches
        let tight = Rings {
            max_skew_ns: 5 * MS,
            ..r
        };
        assert!(tight.newest().is_none());
    }

    #[test]
    fn the_ring_keeps_the_newest_and_recycles_the_oldest_buffer() {
        let mut r = Rings::new(2, 0);
        assert_eq!(push(&mut r, 1, 1, 1), 0, "a blank comes back while filling");
        assert_eq!(push(&mut r, 1, 2, 2), 0);
        assert_eq!(
            push(&mut r, 1, 3, 3),
            1,
            "the oldest image's buffer comes back"
        );
        let held: Vec<u8> = r.rings[1].held().map(|s| s.image[0]).collect();
        assert_eq!(held, [3, 2]);
        r.clear(1);
        assert_eq!(r.rings[1].held().count(), 0);
        // a camera index out of range is ignored, not a panic
        push(&mut r, 7, 1, 1);
    }

    #[test]
    fn a_due_triplet_fills_the_frame_and_a_stale_one_is_not_due() {
        let mut r = Rings::new(2, 0);
        for cam in 0..3 {
            push(&mut r, cam, 100, 10 + cam as u8);
        }
        assert_eq!(due(&r, 2000 * MS, 1500 * MS).unwrap_err(), NoFrame::Stale);
        let t = due(&r, 300 * MS, 1500 * MS).unwrap();
        let mut f = TrinocularFrame::boxed_zeroed();
        fill(&t, 7, &mut f);
        assert_eq!([f.image[0][0], f.image[1][0], f.image[2][0]], [10, 11, 12]);
        assert_eq!((f.header.stamp_ns, f.frame_index), (100 * MS, 7));
        let h = &f.header;
        assert_eq!(
            h.find(Stage::CameraCapture, TraceEvent::Acquired),
            Some(100 * MS)
        );
        assert_eq!(
            h.find(Stage::CameraCapture, TraceEvent::Received),
            Some(105 * MS)
        );
        r.mark_published(100 * MS);
        assert_eq!(due(&r, 300 * MS, 1500 * MS).unwrap_err(), NoFrame::NotNew);
    }

    #[test]
    fn an_older_triplet_is_not_given_out_after_a_newer_one() {
        let mut r = Rings::new(4, 2 * MS);
        for cam in 0..3 {
            push(&mut r, cam, 200, 1);
        }
        r.mark_published(200 * MS);
        // a camera that was behind delivers frames older than the published triplet
        for cam in 0..3 {
            push(&mut r, cam, 150, 2);
        }
        assert!(r.newest().is_none());
    }
}
