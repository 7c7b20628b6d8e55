//! The V4L2 source against real hardware: every `/dev/video*` of this machine that is a capture
//! device at 640x480 in a format camera-capture reads is opened as a camera, streams ten frames
//! through the mmap ring and converts them; their stamps must increase. On a machine without
//! such a device (CI, the development machine) the test says that it skipped, and why.

#![allow(clippy::unwrap_used, clippy::panic)]

use camera_capture::v4l2;

#[test]
fn every_video_device_of_this_machine_streams_or_says_why_not() {
    let nodes = v4l2::video_nodes();
    if nodes.is_empty() {
        eprintln!(
            "SKIPPED: no /dev/video* on this machine; the V4L2 source was not run on hardware"
        );
        return;
    }
    let mut streamed = 0;
    for node in &nodes {
        match v4l2::probe(node, 10) {
            Ok(p) => {
                eprintln!(
                    "{}: {} streams {} (stride {}), {} of 10 driver stamps on the robot clock",
                    node.display(),
                    p.card,
                    p.format,
                    p.stride,
                    p.driver_stamps
                );
                assert!(
                    p.stamps_ns.windows(2).all(|w| w[1] > w[0]),
                    "{}: stamps do not increase: {:?}",
                    node.display(),
                    p.stamps_ns
                );
                streamed += 1;
            }
            // A node that is not a usable camera (a metadata node of a UVC camera, a codec, a
            // camera without 640x480) says so by name; it is not a failure of the driver. A
            // usable one that fails is.
            Err(v4l2::ProbeError::Unusable(why)) => {
                let why = why.to_string();
                assert!(why.contains(&node.display().to_string()), "{why}");
                eprintln!("{}: not usable as a camera: {why}", node.display());
            }
            Err(v4l2::ProbeError::Failed(why)) => panic!("{}: {why}", node.display()),
        }
    }
    if streamed == 0 {
        eprintln!("SKIPPED: no /dev/video* here streams 640x480 in a format camera-capture reads");
    }
}
