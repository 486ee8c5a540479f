//! Small pieces every platform's sim driver needs: its arm's limit table,
//! poses as channel values, the tool frame of a hand pointing along the
//! flange's z, the schedule of a device publishing at its own rate, and the
//! display channels a recording draws the scene from.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use eima_plugin_api::channels::OBJECT_POSE_VALUES;

use crate::{kinematics::Arm, world::World};

/// A pose as the seven values of a pose channel: `x y z qx qy qz qw`.
pub fn pose_array(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords; // x y z w
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

/// The tool centre point `offset` metres along the flange's z, turned half a
/// turn about x: with the flange pointing down, the tool frame is the
/// world's (the top-down grasp's identity orientation).
pub fn tool_along_flange(offset: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, offset),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

impl<const N: usize> Arm<N> {
    /// The joints' lower limits, upper limits and speed limits, rows in that order.
    pub fn limit_table(&self) -> [[f64; N]; 3] {
        let mut out = [[0.0; N]; 3];
        for (i, j) in self.joints().iter().enumerate() {
            out[0][i] = j.min;
            out[1][i] = j.max;
            out[2][i] = j.max_speed;
        }
        out
    }
}

/// An arm as a sim driver starts it: `make` (e.g. [`rv3sb`](crate::rv3sb))
/// placed at the manifest's base pose (`position`, quaternion `x y z w`) with
/// `tool`, its limits replaced by `limits` (the driver's `joint_*`
/// attributes), and `home` checked to be `N` values within them. Errors say
/// what is wrong with the manifest's robot section.
pub fn place_arm<const N: usize>(
    make: impl FnOnce(Isometry3<f64>, Isometry3<f64>) -> Arm<N>,
    name: &str,
    position: [f64; 3],
    orientation: [f64; 4],
    tool: Isometry3<f64>,
    limits: &[[f64; N]; 3],
    home: &[f64],
) -> Result<(Arm<N>, [f64; N]), String> {
    let q: [f64; N] = home
        .try_into()
        .map_err(|_| format!("the {name} has {N} joints; the manifest's robot.home_joints has {}", home.len()))?;
    let [x, y, z, w] = orientation;
    let base = Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    );
    let mut arm = make(base, tool);
    for (i, ((lo, hi), speed)) in limits[0].iter().zip(&limits[1]).zip(&limits[2]).enumerate() {
        arm.set_limits(i, *lo, *hi, *speed);
    }
    if !arm.within_limits(&q) {
        return Err(format!("robot.home_joints {q:?} is outside the joint limits"));
    }
    Ok((arm, q))
}

/// The period of the display channels (`arm.link_poses`,
/// `sim.object_poses`), s: 50 Hz, smooth to the eye and cheap to record.
pub const DISPLAY_PERIOD: f64 = 0.02;

/// Writes `arm.link_poses`: the base, the joint frames 1…N and the tool
/// centre point of `arm` at `q`, world frame, seven values each. `out`
/// holds `link_pose_values(N)` values.
pub fn link_poses<const N: usize>(arm: &Arm<N>, q: &[f64; N], out: &mut [f64]) {
    let frames = arm.frames(q);
    let tool = arm.tool_in_world(q);
    let poses = std::iter::once(arm.base()).chain(frames.iter()).chain(std::iter::once(&tool));
    for (chunk, pose) in out.chunks_exact_mut(7).zip(poses) {
        chunk.copy_from_slice(&pose_array(pose));
    }
}

/// Writes `sim.object_poses`: each object's pose in the world's order, NaN
/// past the last (and past `MAX_DISPLAYED_OBJECTS`).
pub fn object_poses(world: &World, out: &mut [f64; OBJECT_POSE_VALUES]) {
    out.fill(f64::NAN);
    for (chunk, o) in out.chunks_exact_mut(7).zip(&world.objects) {
        chunk.copy_from_slice(&pose_array(&o.pose));
    }
}

/// Whether a device publishing every `period` from time 0 has a sample due
/// at `time_s`; if so, its next time is moved past `time_s`.
pub fn due(next: &mut f64, period: f64, time_s: f64) -> bool {
    if time_s + 1e-9 < *next {
        return false;
    }
    while *next <= time_s + 1e-9 {
        *next += period;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_poses_are_the_base_the_joint_frames_and_the_tool() {
        let base = Isometry3::translation(-0.4, 0.1, 0.0);
        let arm = crate::pa10(base, tool_along_flange(0.1));
        let q = [0.1, -0.3, 0.2, 1.0, -0.1, -1.2, 0.4];
        let mut out = [0.0; eima_plugin_api::channels::link_pose_values(7)];
        link_poses(&arm, &q, &mut out);
        let pose = |k: usize| &out[7 * k..7 * k + 7];
        assert_eq!(pose(0), pose_array(&base));
        let origins = arm.frame_origins(&q);
        for (k, o) in origins.iter().enumerate() {
            assert!((Vector3::from_column_slice(&pose(k + 1)[..3]) - o.coords).norm() < 1e-12, "frame {}", k + 1);
        }
        let tool = pose_array(&arm.tool_in_world(&q));
        assert!(pose(8).iter().zip(tool).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    #[test]
    fn object_poses_fill_the_objects_and_pad_with_nan() {
        let world = World::new(
            &serde_json::from_str(
                r#"{"seed":1,"objects":[{"name":"a","shape":"box","position":[0.4,0,0.05],"size":[0.05,0.05,0.1],"mass":0.3}],
                   "obstacles":[{"name":"table","position":[0.45,0,-0.01],"size":[0.8,1.2,0.02]}]}"#,
            )
            .unwrap(),
        );
        let mut out = [0.0; OBJECT_POSE_VALUES];
        object_poses(&world, &mut out);
        assert_eq!(out[..7], pose_array(&world.objects[0].pose));
        assert!(out[7..].iter().all(|v| v.is_nan()));
    }

    #[test]
    fn a_device_publishes_once_per_period_on_a_faster_clock() {
        let mut next = 0.0;
        let published = (0..1000).filter(|k| due(&mut next, 0.0071, *k as f64 * 0.001)).count();
        assert_eq!(published, (1.0f64 / 0.0071).ceil() as usize);
    }
}
