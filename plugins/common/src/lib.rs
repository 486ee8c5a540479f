//! # eima_common — the hardware-independent bundle
//!
//! The paper's point (§III-C): every arm is driven through one Cartesian
//! velocity interface, so the arm's primitive controllers — and generic
//! transition conditions such as `timeout` — are written once and used by
//! every platform's manifest. This bundle holds them:
//!
//! | id | kind | what it does |
//! |---|---|---|
//! | `common.cartesian_move_to_pose` | controller (arm) | straight-line moves through waypoints, speed-limited |
//! | `common.hold_position` | controller (arm) | commands zero twist |
//! | `common.timeout` | condition | holds once the state has lasted `seconds` |
//! | `common.controllers_done` | condition | holds once every controller of the state is done (`success`) |
//! | `common.hardware_failure` | condition | holds once a driver faulted or a channel went stale (`hardware_failure`) |
//!
//! ```
//! use eima_common::CartesianMoveToPose;
//! use eima_plugin_api::{
//!     ActuatorCommand, AttrValue, AttributeSet, ChannelSlot, Component, PrimitiveController,
//!     SensorFrame, StepStatus, TickContext,
//! };
//!
//! let schema = CartesianMoveToPose::descriptor().attributes;
//! let given = AttributeSet::new().with("positions", AttrValue::Vector(vec![0.5, 0.0, 0.3].into()));
//! let attrs = AttributeSet::resolve(&schema, &given).unwrap();
//! let slot = ChannelSlot { index: 0, offset: 0, len: 7 };
//! let mut c = CartesianMoveToPose::build(&attrs, &[slot]).unwrap();
//!
//! let pose = [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]; // 10 cm short of the target along x
//! let frame = SensorFrame::new(&pose, &[0.0]);
//! let mut out = ActuatorCommand::default();
//! let status = c.step(&frame, &TickContext { dt_s: 0.001, ..Default::default() }, &mut out).unwrap();
//! assert_eq!(status, StepStatus::Running);
//! let v = out.twist().linear;
//! assert!(v[0] > 0.0 && v[1].abs() < 1e-12 && v[2].abs() < 1e-12);
//! ```

mod conditions;
mod move_to_pose;

pub use conditions::{ControllersDone, HardwareFailure, Timeout};
pub use move_to_pose::{CartesianMoveToPose, HoldPosition};

eima_plugin_api::export_bundle! {
    controllers: [CartesianMoveToPose, HoldPosition],
    conditions: [Timeout, ControllersDone, HardwareFailure],
}
