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

use eima_plugin_api::{AttrSpec, AttrValue, AttributeSet, Attributes, PluginError};

mod conditions;
mod hand;
mod sim;
pub mod spec;

pub use conditions::{
    Collision, CollisionAttributes, FingerContact, FingerContactLost, GraspLost, GraspLostAttributes, GraspStable,
    GraspStableAttributes, PadAttributes, PadContact,
};
pub use hand::{
    CONTROL_THRESHOLD_COUNTS, JawMove, MoveSettings, MoveToOpening, MoveToOpeningAttributes, Release,
    ReleaseAttributes, TactileGrasp, TactileGraspAttributes,
};
pub use sim::{MelfaSim, MelfaSimAttributes, tool};

/// Two sets of attributes as one component's: the `shared` ones (declared
/// once, for several components), then its `own`, in that order
/// (`#[derive(Attributes)]` has no flattening). The pad conditions share
/// [`PadAttributes`]; `pg70.move_to_opening` shares [`JawMove`] with
/// `pg70.release`.
#[derive(Debug, Clone, PartialEq)]
pub struct Flattened<S, O> {
    /// The shared attributes.
    pub shared: S,
    /// The component's own.
    pub own: O,
}

impl<S: Attributes, O: Attributes> Attributes for Flattened<S, O> {
    fn schema() -> Vec<AttrSpec> {
        let mut schema = S::schema();
        schema.extend(O::schema());
        schema
    }

    fn from_set(set: &AttributeSet) -> Result<Self, PluginError> {
        Ok(Self { shared: S::from_set(set)?, own: O::from_set(set)? })
    }

    fn set(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError> {
        match index.checked_sub(S::schema().len()) {
            None => self.shared.set(index, value),
            Some(own) => self.own.set(own, value),
        }
    }
}

eima_plugin_api::export_bundle! {
    controllers: [MoveToOpening, TactileGrasp, Release],
    conditions: [FingerContact, FingerContactLost, GraspStable, GraspLost, Collision],
    drivers: [MelfaSim],
}
