//! The DH tables of the two arms of the paper, from `PLATFORMS.md` (kept
//! here, in one place, so a person with the datasheet can correct them).

use nalgebra::Isometry3;

use crate::kinematics::{Arm, DhJoint};

fn joint(d: f64, a: f64, alpha_deg: f64, offset_deg: f64, range_deg: (f64, f64), speed_deg: f64) -> DhJoint {
    DhJoint {
        d,
        a,
        alpha: alpha_deg.to_radians(),
        theta_offset: offset_deg.to_radians(),
        min: range_deg.0.to_radians(),
        max: range_deg.1.to_radians(),
        max_speed: speed_deg.to_radians(),
    }
}

/// The Mitsubishi Melfa RV-3SB, 6 DOF: standard DH after the ARTE toolbox
/// (`robots/MITSUBISHI/rv-3sb/parameters.m`), ranges and speeds from the
/// Mitsubishi specification as PLATFORMS.md gives them.
pub fn rv3sb(base: Isometry3<f64>, tool: Isometry3<f64>) -> Arm<6> {
    Arm::new(
        [
            joint(0.350, 0.095, -90.0, 0.0, (-170.0, 170.0), 250.0),
            joint(0.0, 0.245, 0.0, -90.0, (-90.0, 135.0), 187.0),
            joint(0.0, 0.135, -90.0, 0.0, (-20.0, 171.0), 250.0),
            joint(0.270, 0.0, 90.0, 0.0, (-160.0, 160.0), 412.0),
            joint(0.0, 0.0, -90.0, 0.0, (-120.0, 120.0), 412.0),
            joint(0.085, 0.0, 0.0, 0.0, (-360.0, 360.0), 660.0),
        ],
        base,
        tool,
    )
}

/// The Mitsubishi PA-10, 7 DOF: DH after ARTE (`robots/MITSUBISHI/PA-10_7DOF`),
/// ranges from the OpenHRP3 model; the speeds are **assumed** (catalogue
/// values as remembered, PLATFORMS.md).
pub fn pa10(base: Isometry3<f64>, tool: Isometry3<f64>) -> Arm<7> {
    Arm::new(
        [
            joint(0.315, 0.0, 90.0, 0.0, (-177.0, 177.0), 57.0),
            joint(0.0, 0.0, 90.0, 90.0, (-94.0, 94.0), 57.0),
            joint(0.45, 0.0, -90.0, 0.0, (-174.0, 174.0), 114.0),
            joint(0.0, 0.0, 90.0, 0.0, (-137.0, 137.0), 114.0),
            joint(0.50, 0.0, -90.0, 0.0, (-255.0, 255.0), 360.0),
            joint(0.0, 0.0, 90.0, 0.0, (-165.0, 165.0), 360.0),
            joint(0.08, 0.0, 0.0, 0.0, (-255.0, 255.0), 360.0),
        ],
        base,
        tool,
    )
}
