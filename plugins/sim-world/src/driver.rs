//! Small pieces every platform's sim driver needs: its arm's limit table,
//! poses as channel values, the tool frame of a hand pointing along the
//! flange's z, and the schedule of a device publishing at its own rate.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::{
    kinematics::Arm,
    world::{World, WorldSpec},
};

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
    make: fn(Isometry3<f64>, Isometry3<f64>) -> Arm<N>,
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

/// The world a sim driver is given as JSON (`DriverSetup::world_json`).
pub fn world_from_json(text: &str) -> Result<World, String> {
    if text.is_empty() {
        return Err("the sim backend needs a world (objects, obstacles); none was given".to_owned());
    }
    Ok(World::new(&WorldSpec::from_json(text)?))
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
    fn a_device_publishes_once_per_period_on_a_faster_clock() {
        let mut next = 0.0;
        let published = (0..1000).filter(|k| due(&mut next, 0.0071, *k as f64 * 0.001)).count();
        assert_eq!(published, (1.0f64 / 0.0071).ceil() as usize);
    }
}
