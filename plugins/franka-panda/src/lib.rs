//! # eima_franka_panda
//!
//! A third platform, written as a third party would (only
//! `eima-plugin-api`, `eima-sensing` and `eima-sim-world`): a Franka Emika
//! Panda (7 DOF, kinematics from the URDF this bundle ships,
//! `urdf/panda.urdf`), the Franka Hand (a plain parallel gripper) and the
//! Panda's joint-torque sensing, the only contact sensing it has: no
//! tactile pads, no wrist sensor.
//!
//! - **Driver** `panda.sim` ([`PandaSim`]): arm, wrench estimate and hand in
//!   the shared world, each with libfranka's channels, rates and limits
//!   (figures in [`spec`], the assumed ones marked).
//! - **Hand controllers**: `franka_hand.move`, `franka_hand.grasp` (width and
//!   ε window from the belief's size, force from the believed mass; see
//!   [`hand`]), `franka_hand.release`.
//! - **Conditions**: `franka_hand.grasp_stable`, `franka_hand.grasp_lost`,
//!   `franka_hand.finger_contact`, `franka_hand.finger_contact_lost`,
//!   `franka.collision`; `success`, `timeout` and `hardware_failure` come
//!   from the common bundle.
//!
//! `manifests/franka_panda.toml` maps the abstract vocabulary to them.

mod conditions;
pub mod hand;
mod sim;
pub mod spec;

pub use conditions::{
    Collision, CollisionAttributes, FingerContact, FingerContactLost, GraspLost, GraspLostAttributes, GraspStable,
    GraspStableAttributes, LOAD_FILTER_S, Load, SamplesAttributes,
};
pub use hand::{Grasp, GraspAttributes, Move, MoveAttributes, Release};
pub use sim::{PandaSim, PandaSimAttributes, read_chain};

eima_plugin_api::export_bundle! {
    controllers: [Move, Grasp, Release],
    conditions: [GraspStable, GraspLost, FingerContact, FingerContactLost, Collision],
    drivers: [PandaSim],
}

#[cfg(test)]
mod tests {
    use eima_plugin_api::Attributes;
    use eima_sim_world::Rng;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    use crate::{PandaSimAttributes, read_chain, spec::*};

    /// Craig's modified-DH link transform: Tx(a) Rx(α) Tz(d) Rz(θ).
    fn mdh(a: f64, d: f64, alpha: f64, theta: f64) -> Isometry3<f64> {
        Isometry3::translation(a, 0.0, 0.0)
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
            )
            * Isometry3::translation(0.0, 0.0, d)
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
            )
    }

    fn difference(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        let r = (a.rotation.to_rotation_matrix().matrix() - b.rotation.to_rotation_matrix().matrix()).amax();
        r.max((a.translation.vector - b.translation.vector).amax())
    }

    /// The shipped URDF's chain is PLATFORMS.md's modified-DH table: at
    /// random joint values (anywhere in the limits) and a random base, every
    /// link frame and the flange agree to 1e-12; its limits are the table's.
    #[test]
    fn the_urdf_chain_is_the_modified_dh_table_to_1e_12() {
        let chain = read_chain(&PandaSimAttributes::defaults().unwrap()).unwrap();
        let names: Vec<&str> = chain.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, (1..=7).map(|i| format!("panda_joint{i}")).collect::<Vec<_>>());
        for (i, j) in chain.joints.iter().enumerate() {
            assert_eq!((j.min, j.max, j.max_speed), (JOINT_MIN[i], JOINT_MAX[i], JOINT_MAX_SPEED[i]), "{}", j.name);
        }
        let mut rng = Rng::new(20261217);
        let mut worst: f64 = 0.0;
        for _ in 0..2000 {
            let base = Isometry3::new(
                Vector3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform()),
                Vector3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, 6.0 * rng.uniform() - 3.0),
            );
            let arm = chain.arm::<7>(base, Isometry3::identity()).unwrap();
            let q: [f64; 7] = std::array::from_fn(|i| JOINT_MIN[i] + (JOINT_MAX[i] - JOINT_MIN[i]) * rng.uniform());
            let frames = arm.frames(&q);
            let mut t = base;
            for i in 0..7 {
                let [a, d, alpha] = MDH[i];
                t *= mdh(a, d, alpha, q[i]);
                if i < 6 {
                    worst = worst.max(difference(&frames[i], &t));
                }
            }
            let [a, d, alpha] = MDH[7];
            let flange = t * mdh(a, d, alpha, 0.0);
            worst = worst.max(difference(&frames[6], &flange));
            worst = worst.max(difference(&arm.flange_in_base(&q), &(base.inverse() * flange)));
            // The tool centre point: along the flange's z, turned −45° about it.
            let tcp = flange
                * Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, FINGERTIP_TCP_OFFSET),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_4),
                );
            worst = worst.max(difference(&(flange * chain.tool), &tcp));
        }
        assert!(worst <= 1e-12, "the URDF chain is {worst:e} from the modified-DH table");
    }

    /// The `urdf` attribute names a file (the runtime resolves a relative
    /// one against the manifest's folder), and a URDF with a prismatic joint
    /// on the chain is refused at its file:line.
    #[test]
    fn the_urdf_is_a_file_attribute_and_a_prismatic_joint_on_the_chain_is_refused() {
        let schema = PandaSimAttributes::schema();
        assert!(schema.iter().any(|s| s.name == "urdf" && s.file), "urdf is a file attribute");
        let mut a = PandaSimAttributes::defaults().unwrap();
        let dir = std::env::temp_dir().join(format!("panda-urdf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = SHIPPED_URDF.replacen(
            "<joint name=\"panda_joint4\" type=\"revolute\">",
            "<joint name=\"panda_joint4\" type=\"prismatic\">",
            1,
        );
        let line = bad.lines().position(|l| l.contains("panda_joint4\" type")).unwrap() + 1;
        let file = dir.join("bad.urdf");
        std::fs::write(&file, bad).unwrap();
        a.urdf = file.display().to_string();
        let e = read_chain(&a).unwrap_err();
        assert!(e.starts_with(&format!("{}:{line}: ", file.display())), "{e}");
        assert!(e.contains("prismatic"), "{e}");
    }

    /// The ready pose of the manifest points the tool down above the table.
    #[test]
    fn the_ready_pose_points_the_tool_down() {
        let chain = read_chain(&PandaSimAttributes::defaults().unwrap()).unwrap();
        let tool = chain.tool
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            );
        let arm = chain.arm::<7>(Isometry3::identity(), tool).unwrap();
        use std::f64::consts::*;
        let home = [0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4];
        let t = arm.tool_in_world(&home);
        assert!(t.rotation.angle() < 1e-9, "{t}");
        assert!((t.translation.vector - Vector3::new(0.307, 0.0, 0.487 - 0.05)).norm() < 0.01, "{t}");
        for p in [[0.45, 0.0, 0.23], [0.45, 0.0, 0.08], [0.45, 0.2, 0.23], [0.45, 0.2, 0.08]] {
            let target = Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), Default::default());
            assert!(arm.inverse(&target, &home).is_some(), "{p:?} is out of reach");
        }
    }
}
