//! The emulated frame grabber: the three cameras rendered from the robot's true pose and
//! delivered as one interleaved RGB frame on `sim/frame_grabber`, channel `i` being camera `i`,
//! the way the paper's robot grabbed its three gray cameras through one RGB grabber.
//!
//! Rendering takes tens of milliseconds, so it runs on a thread of its own: the real-time loop
//! hands it a pose and picks up the finished frame later, and the laser and the base never wait
//! for a frame. The loop publishes the frame (a copy into the loaned sample) stamped with the
//! time of the pose it shows: the exposure time.

use anyhow::{Context as _, Result};
use geometry::Pose2;
use geometry::camera::Rig;
use ipc_types::{
    GrabbedFrame, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH, RGB_BYTES, interleave_channels,
};
use rand_chacha::ChaCha8Rng;
use runtime::Publisher;
use sim::{RenderConfig, Renderer, World};
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};
use std::thread::JoinHandle;

/// What the loop asks the render thread for.
struct Request {
    robot_in_world: Pose2,
    stamp_ns: u64,
    rgb: Vec<u8>,
}

/// A rendered frame coming back.
struct Frame {
    stamp_ns: u64,
    rgb: Vec<u8>,
}

/// The grabber: a render thread and the frames in flight.
pub struct Grabber {
    requests: Option<SyncSender<Request>>,
    frames: Receiver<Result<Frame, String>>,
    spare: Option<Vec<u8>>,
    busy: bool,
    frame_index: u64,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Grabber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Grabber")
            .field("busy", &self.busy)
            .field("frame_index", &self.frame_index)
            .finish_non_exhaustive()
    }
}

impl Grabber {
    /// Starts the render thread for `world_file` seen by `rig`. Fails (before the run starts)
    /// when the world cannot be rendered with this rig.
    pub fn start(
        world_file: &Path,
        rig: Rig,
        render: RenderConfig,
        rng: ChaCha8Rng,
    ) -> Result<Self> {
        let world = World::load(world_file).map_err(|e| anyhow::anyhow!("{e}"))?;
        let renderer = Renderer::new(&world, &rig, &render)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .context("camera rig")?;
        let (requests, todo) = sync_channel::<Request>(1);
        let (done, frames) = sync_channel(1);
        let thread = std::thread::Builder::new()
            .name("grabber".into())
            .spawn(move || render_loop(renderer, rng, &todo, &done))
            .context("starting the render thread")?;
        Ok(Grabber {
            requests: Some(requests),
            frames,
            spare: Some(vec![0; RGB_BYTES]),
            busy: false,
            frame_index: 0,
            thread: Some(thread),
        })
    }

    /// Asks for a frame of the robot at `robot_in_world` (its true pose at `stamp_ns`). Ignored
    /// while the previous frame is still rendering: the grabber drops a frame rather than
    /// queueing behind a slow renderer. Returns whether the frame was taken.
    pub fn expose(&mut self, robot_in_world: Pose2, stamp_ns: u64) -> bool {
        if self.busy {
            return false;
        }
        let (Some(requests), Some(rgb)) = (&self.requests, self.spare.take()) else {
            return false;
        };
        self.busy = requests
            .send(Request {
                robot_in_world,
                stamp_ns,
                rgb,
            })
            .is_ok();
        self.busy
    }

    /// Publishes the frame rendered since the last call, if any.
    pub fn publish_ready(&mut self, out: &mut Publisher<GrabbedFrame>) -> Result<bool> {
        let frame = match self.frames.try_recv() {
            Ok(frame) => frame,
            Err(TryRecvError::Empty) => return Ok(false),
            Err(TryRecvError::Disconnected) => anyhow::bail!("the render thread stopped"),
        };
        self.busy = false;
        let frame = frame.map_err(|e| anyhow::anyhow!("rendering failed: {e}"))?;
        let index = self.frame_index;
        out.send(|g| {
            g.header.stamp_ns = frame.stamp_ns;
            g.width = IMAGE_WIDTH as u32;
            g.height = IMAGE_HEIGHT as u32;
            g.frame_index = index;
            g.rgb.copy_from_slice(&frame.rgb);
        })?;
        self.frame_index += 1;
        self.spare = Some(frame.rgb);
        Ok(true)
    }
}

impl Drop for Grabber {
    fn drop(&mut self) {
        // Closing the request channel ends the render loop.
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn render_loop(
    mut renderer: Renderer,
    mut rng: ChaCha8Rng,
    todo: &Receiver<Request>,
    done: &SyncSender<Result<Frame, String>>,
) {
    let mut images = vec![0u8; 3 * IMAGE_PIXELS];
    while let Ok(mut req) = todo.recv() {
        let (a, rest) = images.split_at_mut(IMAGE_PIXELS);
        let (b, c) = rest.split_at_mut(IMAGE_PIXELS);
        let result = renderer
            .render(req.robot_in_world, &mut rng, [a, b, c])
            .map_err(|e| e.to_string())
            .map(|()| {
                let (a, rest) = images.split_at(IMAGE_PIXELS);
                let (b, c) = rest.split_at(IMAGE_PIXELS);
                interleave_channels([a, b, c], &mut req.rgb);
                Frame {
                    stamp_ns: req.stamp_ns,
                    rgb: req.rgb,
                }
            });
        if done.send(result).is_err() {
            return;
        }
    }
}
