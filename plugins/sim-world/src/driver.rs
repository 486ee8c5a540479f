//! Small pieces every platform's sim driver needs: its arm's limit table,
//! poses as channel values, the tool frame of a hand pointing along the
//! flange's z, and the schedule of a device publishing at its own rate.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::kinematics::Arm;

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
