//! JSON form of every topic, field by field (units stay in the field names).
//!
//! Counted arrays print their elements in use (`range_m` has `count` entries); fixed arrays
//! print whole (a trinocular frame prints its 3 x 307 200 pixels); text fields print as strings;
//! enumeration codes print as their names.

use ipc_types::*;
use serde_json::{Map, Value, json};

pub trait ToJson {
    fn to_json(&self) -> Value;
}

macro_rules! scalar {
    ($($t:ty),*) => {$(
        impl ToJson for $t {
            fn to_json(&self) -> Value {
                json!(*self)
            }
        }
    )*};
}
scalar!(u8, u32, u64, f32, f64);

impl<T: ToJson + ?Sized> ToJson for &T {
    fn to_json(&self) -> Value {
        (**self).to_json()
    }
}

impl<T: ToJson> ToJson for [T] {
    fn to_json(&self) -> Value {
        Value::Array(self.iter().map(ToJson::to_json).collect())
    }
}

/// Builds an object from `field = expression` pairs, in order.
macro_rules! object {
    ($($k:literal => $v:expr),* $(,)?) => {{
        let mut m = Map::new();
        $( m.insert($k.to_owned(), ToJson::to_json(&$v)); )*
        Value::Object(m)
    }};
}

struct Text<'a>(&'a [u8]);
impl ToJson for Text<'_> {
    fn to_json(&self) -> Value {
        json!(text_from_bytes(self.0))
    }
}

impl ToJson for Value {
    fn to_json(&self) -> Value {
        self.clone()
    }
}

impl ToJson for topics_json::Pose {
    fn to_json(&self) -> Value {
        object! {"x_m" => self.x_m, "y_m" => self.y_m, "theta_rad" => self.theta_rad}
    }
}

impl ToJson for topics_json::Point2 {
    fn to_json(&self) -> Value {
        object! {"x_m" => self.x_m, "y_m" => self.y_m}
    }
}

mod topics_json {
    pub use ipc_types::topics::{Point2, Pose};
}

impl ToJson for Header {
    fn to_json(&self) -> Value {
        let trace: Vec<Value> = self
            .stamps()
            .iter()
            .map(|s| {
                json!({
                    "stage": Stage::from_code(s.stage).map_or("?", Stage::name),
                    "event": TraceEvent::from_code(s.event).map_or("?", TraceEvent::name),
                    "t_ns": s.t_ns,
                })
            })
            .collect();
        object! {
            "seq" => self.seq,
            "stamp_ns" => self.stamp_ns,
            "trace_dropped" => self.trace_dropped,
            "trace" => Value::Array(trace),
        }
    }
}

fn name_or_code<E>(code: u8, f: impl Fn(u8) -> Option<E>, name: impl Fn(E) -> String) -> Value {
    f(code).map_or_else(|| json!(code), |e| json!(name(e)))
}

impl ToJson for LidarScan {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "device_stamp_ms" => self.device_stamp_ms,
            "count" => self.count,
            "beam_dt_ns" => self.beam_dt_ns,
            "scan_period_ns" => self.scan_period_ns,
            "first_angle_rad" => self.first_angle_rad,
            "angle_step_rad" => self.angle_step_rad,
            "min_range_m" => self.min_range_m,
            "max_range_m" => self.max_range_m,
            "range_m" => self.ranges(),
            "lost_beams" => self.lost_beams,
            "lost" => lost_beams(&self.lost, self.ranges().len()),
        }
    }
}

/// The indexes of the beams a mask flags.
fn lost_beams(mask: &BeamMask, n: usize) -> Value {
    json!((0..n).filter(|&i| mask.contains(i)).collect::<Vec<_>>())
}

impl ToJson for Odometry {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "pose_odom" => self.pose_odom,
            "v_mps" => self.v_mps,
            "w_radps" => self.w_radps,
            "battery_v" => self.battery_v,
            "flags" => self.flags,
        }
    }
}

impl ToJson for TrinocularFrame {
    fn to_json(&self) -> Value {
        let images: Vec<Value> = self.image.iter().map(|i| i[..].to_json()).collect();
        object! {
            "header" => self.header,
            "width" => self.width,
            "height" => self.height,
            "frame_index" => self.frame_index,
            "image" => Value::Array(images),
        }
    }
}

impl ToJson for GrabbedFrame {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "width" => self.width,
            "height" => self.height,
            "frame_index" => self.frame_index,
            "rgb" => self.rgb[..],
        }
    }
}

impl ToJson for DoorObservation {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "door_in_robot" => self.door_in_robot,
            "covariance" => self.covariance[..],
            "width_m" => self.width_m,
            "state" => name_or_code(self.state, DoorState::from_code, |s| format!("{s:?}").to_lowercase()),
            "source" => name_or_code(self.source, DoorSource::from_code, |s| format!("{s:?}").to_lowercase()),
        }
    }
}

impl ToJson for SectorScan {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "robot_in_odom" => self.robot_in_odom,
            "laser_in_robot" => self.laser_in_robot,
            "sectors" => self.sectors,
            "scans" => self.scans,
            "count" => self.count,
            "point" => self.points(),
        }
    }
}

impl ToJson for PlanarScan {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "robot_in_odom" => self.robot_in_odom,
            "laser_in_robot" => self.laser_in_robot,
            "count" => self.count,
            "first_angle_rad" => self.first_angle_rad,
            "angle_step_rad" => self.angle_step_rad,
            "max_range_m" => self.max_range_m,
            "range_m" => self.ranges(),
            "lost_beams" => self.lost_beams,
            "lost" => lost_beams(&self.lost, self.ranges().len()),
        }
    }
}

impl ToJson for DoorEstimate {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "door_in_robot" => self.door_in_robot,
            "covariance" => self.covariance[..],
            "goal_in_robot" => self.goal_in_robot,
            "robot_in_odom" => self.robot_in_odom,
            "width_m" => self.width_m,
            "last_mahalanobis_d2" => self.last_mahalanobis_d2,
            "planar_scans" => self.planar_scans,
            "holes_seen" => self.holes_seen,
            "relocations" => self.relocations,
            "status" => name_or_code(self.status, DoorStatus::from_code, |s| format!("{s:?}").to_lowercase()),
        }
    }
}

impl ToJson for MotorCommand {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "v_mps" => self.v_mps,
            "w_radps" => self.w_radps,
            "valid_until_ns" => self.valid_until_ns,
        }
    }
}

impl ToJson for AppliedCommand {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "v_mps" => self.v_mps,
            "w_radps" => self.w_radps,
            "deadman" => self.deadman,
        }
    }
}

impl ToJson for Heartbeat {
    fn to_json(&self) -> Value {
        let counters: Map<String, Value> = self.counters().map(|(k, v)| (k, json!(v))).collect();
        object! {
            "header" => self.header,
            "process" => Text(&self.process),
            "pid" => self.pid,
            "state" => name_or_code(self.state, ProcessState::from_code, |s| s.name().to_owned()),
            "cycles" => self.cycles,
            "counters" => Value::Object(counters),
            "reason" => Text(&self.reason),
        }
    }
}

impl ToJson for GroundTruth {
    fn to_json(&self) -> Value {
        object! {
            "header" => self.header,
            "robot_in_world" => self.robot_in_world,
            "door_in_world" => self.door_in_world,
            "v_mps" => self.v_mps,
            "w_radps" => self.w_radps,
            "sim_time_ns" => self.sim_time_ns,
            "flags" => self.flags,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motor_command_fields_by_hand() {
        let mut h = Header {
            seq: 7,
            stamp_ns: 100,
            ..Header::default()
        };
        h.stamp(Stage::Navigator, TraceEvent::Published, 150);
        let cmd = MotorCommand {
            header: h,
            v_mps: 0.25,
            w_radps: -0.5,
            valid_until_ns: 400,
        };
        let v = cmd.to_json();
        assert_eq!(v["header"]["seq"], 7);
        assert_eq!(v["header"]["stamp_ns"], 100);
        assert_eq!(v["header"]["trace"][0]["stage"], "navigator");
        assert_eq!(v["header"]["trace"][0]["event"], "published");
        assert_eq!(v["header"]["trace"][0]["t_ns"], 150);
        assert_eq!(v["v_mps"], 0.25);
        assert_eq!(v["w_radps"], -0.5);
        assert_eq!(v["valid_until_ns"], 400);
        assert_eq!(v.as_object().unwrap().len(), 4);
    }
}
