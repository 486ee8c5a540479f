//! # eima_melfa_rv3sb_pg70
//!
//! The platform bundle of the paper's first robot: a Mitsubishi Melfa
//! RV-3SB arm (6 DOF), a Schunk PG70 parallel-jaw gripper and a Weiss
//! tactile pad on each finger.
//!
//! - **Driver** `melfa.sim` ([`MelfaSim`]): the three devices simulated in
//!   the shared world of `eima-sim-world`, each with its real channels,
//!   rate, resolution and noise (figures in [`spec`], from `PLATFORMS.md`,
//!   the assumed ones marked).
//! - **Hand controllers**: `pg70.move_to_opening` (preshape, open),
//!   `pg70.tactile_grasp` (close until both pads touch, then hold the pad
//!   force at a target from the believed mass, a friction estimate and a
//!   safety factor), `pg70.release`.
//! - **Conditions**, from the sensor frame only: `weiss.finger_contact`,
//!   `weiss.finger_contact_lost`, `weiss.grasp_stable`, `weiss.grasp_lost`
//!   (the slip signal: centre-of-pressure drift and a changing tactile
//!   pattern), `melfa.collision` (the arm's wrench estimate).
//!
//! The arm itself is driven by the common bundle's Cartesian controllers
//! (`common.cartesian_move_to_pose`) over the velocity interface every arm
//! speaks. `manifests/melfa_rv3sb_pg70.toml` maps the abstract vocabulary to
//! these components.
//!
//! ```
//! use eima_melfa_rv3sb_pg70::spec;
//!
//! // A pad pressed evenly over its middle two rows at 1000 counts: 12 cells
//! // of 1000 / 3500 × 250 kPa × (3.4 mm)².
//! let mut cells = [0.0; spec::WEISS_CELLS];
//! cells[6 * spec::WEISS_COLS..8 * spec::WEISS_COLS].fill(1000.0);
//! let r = spec::WEISS_PAD.read(&cells, 30.0);
//! assert_eq!(r.active, 12);
//! assert!((r.force - 12.0 * 1000.0 / 3500.0 * 250e3 * 0.0034 * 0.0034).abs() < 1e-9);
//! ```

mod conditions;
mod hand;
mod sim;
pub mod spec;

pub use conditions::{Collision, FingerContact, FingerContactLost, GraspLost, GraspStable, PadContact};
pub use hand::{CONTROL_THRESHOLD_COUNTS, MoveToOpening, Release, TactileGrasp};
pub use sim::{MelfaSim, tool};

eima_plugin_api::export_bundle! {
    controllers: [MoveToOpening, TactileGrasp, Release],
    conditions: [FingerContact, FingerContactLost, GraspStable, GraspLost, Collision],
    drivers: [MelfaSim],
}
