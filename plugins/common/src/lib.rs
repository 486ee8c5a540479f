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
//! Each component declares its attributes once, on a struct
//! (`#[derive(Attributes)]`), and reads `arm.pose` through a typed handle;
//! in-process, one is built and stepped as the runtime does:
//!
//! ```
//! use eima_common::{CartesianMoveToPose, MoveToPoseAttributes};
//! use eima_plugin_api::{
//!     AttrValue, AttributeSet, Attributes, ChannelSlot, Command, Component, Inputs, PrimitiveController,
//!     SensorFrame, StepStatus, TickContext,
//! };
//!
//! let given = AttributeSet::new().with("positions", AttrValue::Vector(vec![0.5, 0.0, 0.3].into()));
//! let attributes = MoveToPoseAttributes::parse(&given).unwrap(); // checked, defaults filled in
//! let slots = [ChannelSlot { index: 0, offset: 0, len: 7 }]; // `arm.pose`, alone in the frame
//! let inputs = Inputs::new(CartesianMoveToPose::ID, CartesianMoveToPose::READS, &slots);
//! let mut c = CartesianMoveToPose::build(attributes, &inputs).unwrap();
//!
//! let pose = [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]; // 10 cm short of the target along x
//! let frame = SensorFrame::new(&pose, &[0.0]);
//! let mut out = Command::None;
//! let status = c.step(&frame, &TickContext { dt_s: 0.001, ..Default::default() }, &mut out).unwrap();
//! assert_eq!(status, StepStatus::Running);
//! let v = out.twist().unwrap().linear;
//! assert!(v[0] > 0.0 && v[1].abs() < 1e-12 && v[2].abs() < 1e-12);
//! ```

mod conditions;
mod move_to_pose;

pub use conditions::{ControllersDone, HardwareFailure, Timeout, TimeoutAttributes};
pub use move_to_pose::{CartesianMoveToPose, HoldPosition, MoveToPoseAttributes};

eima_plugin_api::export_bundle! {
    controllers: [CartesianMoveToPose, HoldPosition],
    conditions: [Timeout, ControllersDone, HardwareFailure],
}
