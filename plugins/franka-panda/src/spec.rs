//! Every figure of the platform, in one place, with its source
//! (`PLATFORMS.md`, "Platform 3") or marked **assumed** where no public
//! figure was found, so a person with the datasheet can correct it here;
//! and the platform's own sensor channels, named after libfranka's
//! `RobotState` and `GripperState` fields (the arm's pose and joints are the
//! well-known [`eima_plugin_api::channels`]).

use eima_plugin_api::Channel;

/// The URDF this bundle ships (`urdf/panda.urdf`), compiled in: the driver's
/// default when its `urdf` attribute is empty.
pub const SHIPPED_URDF: &str = include_str!("../urdf/panda.urdf");
/// How errors name the shipped URDF.
pub const SHIPPED_URDF_NAME: &str = "plugins/franka-panda/urdf/panda.urdf";
/// The chain's links in the shipped URDF: base, flange, tool centre point.
pub const LINKS: [&str; 3] = ["panda_link0", "panda_link8", "panda_fingertip_tcp"];

/// The modified-DH table (Craig's convention, FCI docs): a (m), d (m), α (rad)
/// for joints 1–7, then the flange (a = 0, d = 0.107, α = 0). The URDF is
/// written from it; a test checks the two agree.
pub const MDH: [[f64; 3]; 8] = [
    [0.0, 0.333, 0.0],
    [0.0, 0.0, -std::f64::consts::FRAC_PI_2],
    [0.0, 0.316, std::f64::consts::FRAC_PI_2],
    [0.0825, 0.0, std::f64::consts::FRAC_PI_2],
    [-0.0825, 0.384, -std::f64::consts::FRAC_PI_2],
    [0.0, 0.0, std::f64::consts::FRAC_PI_2],
    [0.088, 0.0, std::f64::consts::FRAC_PI_2],
    [0.0, 0.107, 0.0],
];
/// Joint position limits, rad (FCI docs).
pub const JOINT_MIN: [f64; 7] = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973];
/// See [`JOINT_MIN`].
pub const JOINT_MAX: [f64; 7] = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Joint speed limits, rad/s (FCI docs).
pub const JOINT_MAX_SPEED: [f64; 7] = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100];
/// Joint acceleration limits, rad/s² (FCI docs).
pub const JOINT_MAX_ACCELERATION: [f64; 7] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
/// Cartesian limits of the rate limiter: translation m/s, m/s²; rotation rad/s, rad/s² (FCI docs).
pub const CARTESIAN_LIMITS: [[f64; 2]; 2] = [[1.7, 13.0], [2.5, 25.0]];
/// The control period of libfranka's real-time loop, s (1 kHz).
pub const CONTROL_PERIOD: f64 = 0.001;
/// Consecutive lost 1 ms command packets after which the robot stops with its
/// communication_constraints_violation reflex (**assumed**: about 20;
/// libfranka extrapolates the first kTolNumberPacketsLost = 3).
pub const REFLEX_PACKETS: u32 = 20;
/// How fast the reflex stops the tool, m/s² and rad/s² (**assumed**).
pub const REFLEX_DECELERATION: [f64; 2] = [10.0, 20.0];

/// Standard gravity as the platform's models take it, m/s².
pub const GRAVITY: f64 = 9.81;

/// The Franka Hand's largest opening, m (FCI docs: gripper max_width).
pub const HAND_MAX_WIDTH: f64 = 0.080;
/// Its largest finger speed on the opening, m/s (**assumed**: 0.1).
pub const HAND_MAX_SPEED: f64 = 0.1;
/// Its fingers' acceleration on the opening, m/s² (**assumed**).
pub const HAND_ACCELERATION: f64 = 0.5;
/// Its continuous grasp force, N (datasheet: 70 N continuous, 140 N max).
pub const HAND_MAX_FORCE: f64 = 70.0;
/// How often the hand's state is read, s (**assumed**: ≈ 30 Hz).
pub const HAND_PERIOD: f64 = 1.0 / 30.0;
/// libfranka's default ε of a grasp, m (Gripper::grasp).
pub const DEFAULT_EPSILON: f64 = 0.005;
/// The fingertip pad: width across the finger (grasp-frame x) and height
/// (z), m, and the fingers' stiffness, N/m (**assumed**).
pub const FINGER_PAD: [f64; 3] = [0.022, 0.018, 5.0e4];
/// Each fingertip's shear stiffness with the finger behind it: tangential
/// force per metre an object moves in the grip, N/m (**assumed**: 5 kN/m, a
/// 0.5 kg bottle hangs 0.5 mm below where it was grasped). It makes a lift
/// load the fingers gradually, so a slip shows as the static peak 2μ_sF
/// falling to the kinetic 2μ_kF in the wrench estimate.
pub const FINGER_SHEAR_STIFFNESS: f64 = 5.0e3;
/// Finger thickness across the grip, m (**assumed**); the fingers reach from
/// the hand's housing to just below the tool centre point.
pub const FINGER_THICKNESS: f64 = 0.012;
/// Where the fingers start beyond the flange, m (franka_description: 0.0584).
pub const FINGER_BASE: f64 = 0.0584;
/// The hand's housing, x y z, m (**assumed**, about the Franka Hand's).
pub const HOUSING_SIZE: [f64; 3] = [0.06, 0.20, 0.058];
/// The stock tool centre point beyond the flange, m (franka_ros F_T_EE).
pub const TCP_OFFSET: f64 = 0.1034;
/// The tool centre point of the longer fingertips eima uses, beyond the flange, m
/// (**assumed**: 50 mm longer; link `panda_fingertip_tcp` of the URDF).
pub const FINGERTIP_TCP_OFFSET: f64 = 0.1534;

/// The external wrench estimate's noise: force N, torque N·m standard
/// deviation (PLATFORMS.md: σ ≈ 0.5 N; the torque's **assumed**).
pub const WRENCH_NOISE: [f64; 2] = [0.5, 0.05];
/// The estimate's slowly drifting bias: at most force N, torque N·m (≈ 2 N,
/// **assumed**), wandering over periods of [`DRIFT_PERIOD_S`].
pub const WRENCH_DRIFT: [f64; 2] = [2.0, 0.2];
/// The drift's periods, s: each axis gets one in this range (**assumed**).
pub const DRIFT_PERIOD_S: [f64; 2] = [20.0, 60.0];
/// Default contact and collision thresholds of setCollisionBehavior: force
/// N, torque N·m (**assumed**: libfranka's examples use 20 N / 20 N·m; lower
/// here so a guarded move feels a touch).
pub const CONTACT_THRESHOLD: [f64; 2] = [10.0, 5.0];
/// See [`CONTACT_THRESHOLD`].
pub const COLLISION_THRESHOLD: [f64; 2] = [20.0, 10.0];
/// Stiffness of a contact between the robot and the world, N/m (**assumed**).
pub const CONTACT_STIFFNESS: f64 = 5000.0;

/// `O_F_ext_hat_K`: the estimated external wrench on the end effector, base axes.
pub const EXTERNAL_WRENCH: Channel<[f64; 6]> =
    Channel::new("franka.o_f_ext_hat_k", "N, N·m (external, on the tool centre point, base axes)");
/// `tau_ext_hat_filtered`: the estimated external joint torques.
pub const EXTERNAL_TORQUES: Channel<[f64; 7]> = Channel::new("franka.tau_ext_hat_filtered", "N·m (J1 … J7)");
/// `cartesian_contact`: each Cartesian axis beyond its contact threshold.
pub const CARTESIAN_CONTACT: Channel<[f64; 6]> =
    Channel::new("franka.cartesian_contact", "1 or 0 per axis (x y z, then about x y z; base axes)");
/// `cartesian_collision`: each Cartesian axis beyond its collision threshold.
pub const CARTESIAN_COLLISION: Channel<[f64; 6]> =
    Channel::new("franka.cartesian_collision", "1 or 0 per axis (x y z, then about x y z; base axes)");
/// `GripperState::width`: the opening between the fingers.
pub const HAND_WIDTH: Channel<f64> = Channel::new("franka_hand.width", "m");
/// `GripperState::is_grasped`: the last grasp's width lies in its ε window.
pub const HAND_IS_GRASPED: Channel<f64> = Channel::new("franka_hand.is_grasped", "1 grasped, 0 not");
