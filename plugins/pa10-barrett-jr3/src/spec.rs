//! Every figure of the platform, in one place, with its source
//! (`PLATFORMS.md`) or marked **assumed** where no public figure was found,
//! and the platform's own sensor channels (the arm's are the well-known ones
//! of `eima_plugin_api::channels`).

use eima_plugin_api::Channel;
use eima_sensing::WEISS_6X13;
use eima_sim_world::BarrettGeometry;
use nalgebra::Vector2;

/// The PA-10's servo command cycle, s (2 ms; orca-robotics MhiPA10Arcnet docs).
pub const SERVO_PERIOD: f64 = 0.002;
/// Missed command cycles after which the servo brakes (3; same source).
pub const WATCHDOG_CYCLES: u32 = 3;
/// How fast the braked arm slows the tool, m/s² (**assumed**).
pub const BRAKE_DECELERATION: f64 = 5.0;
/// How fast the braked arm slows the tool's rotation, rad/s² (**assumed**).
pub const BRAKE_ANGULAR_DECELERATION: f64 = 10.0;

/// The JR3's thickness between flange and hand, m (**assumed**).
pub const JR3_THICKNESS: f64 = 0.0381;
/// The Barrett's base (flange side) to its palm, m (**assumed**).
pub const BARRETT_BASE_TO_PALM: f64 = 0.08;
/// The tool centre point (between the fingertips) below the palm, m.
pub const PALM_TO_TCP: f64 = 0.125;
/// The tool centre point below the flange, m.
pub const TOOL_OFFSET: f64 = JR3_THICKNESS + BARRETT_BASE_TO_PALM + PALM_TO_TCP;

/// The BH8-280's finger speed, rad/s (**assumed**: 2.0 rad/s proximal).
pub const FINGER_SPEED: f64 = 2.0;
/// Largest fingertip force, N (≈ 20 N stall; BH8 manual).
pub const FINGER_MAX_FORCE: f64 = 20.0;
/// The force a finger holding still resists: its worm drive is not
/// back-drivable (BH8 manual); twice the stall force (**assumed**).
pub const FINGER_HOLD_FORCE: f64 = 40.0;
/// Strain gauge counts at no load (≈ 2000 of 12 bits; Barrett wiki).
pub const STRAIN_ZERO: f64 = 2000.0;
/// Strain gauge counts per N·m about the distal joint (±1 N·m over the 12-bit range, **assumed** linear).
pub const STRAIN_COUNTS_PER_NM: f64 = 2000.0;
/// Strain gauge noise, counts standard deviation (**assumed**).
pub const STRAIN_NOISE: f64 = 3.0;
/// The lever from the distal joint to the fingertip pad's centre, m (**assumed**).
pub const STRAIN_LEVER: f64 = 0.04;
/// How often the hand's positions and strain gauges are read, s (**assumed**: 250 Hz).
pub const HAND_PERIOD: f64 = 0.004;
/// Proximal torque at which the TorqueSwitch releases the distal link, N·m (**assumed**).
pub const BREAKAWAY_TORQUE: f64 = 1.0;

/// F1 and F2's proximal joints stand 25 mm either side of the palm's
/// centre line (bh280.urdf.xacro) and this far across from it, so that all
/// three proximal joints are 50 mm from the point where the closing lines
/// meet (F3's distance): fingers closing together touch a centred object
/// together, m.
pub const KNUCKLE_Y: f64 = 0.043_301_270_189_221_93; // √(0.05² − 0.025²)

/// The BH8-280's geometry (bh280.urdf.xacro; distal length and stiffness **assumed**).
pub fn barrett_geometry() -> BarrettGeometry {
    BarrettGeometry {
        knuckles: [Vector2::new(0.025, KNUCKLE_Y), Vector2::new(-0.025, KNUCKLE_Y), Vector2::new(0.0, -0.05)],
        palm_height: PALM_TO_TCP,
        proximal: 0.0699,
        distal: 0.058,
        coupling: 48.0 / 140.0,
        max_angles: [140f64.to_radians(), 48f64.to_radians()],
        max_spread: std::f64::consts::PI,
        breakaway_torque: BREAKAWAY_TORQUE,
        stiffness: 2.0e4,
        pad: [WEISS_6X13.cols as f64 * WEISS_6X13.pitch, WEISS_6X13.rows as f64 * WEISS_6X13.pitch],
        hold_force: FINGER_HOLD_FORCE,
    }
}

/// The spread at which F1 and F2 close towards the palm's centre, opposing
/// F3 across it (the three-finger grasp of an upright object), rad.
pub fn centre_spread() -> f64 {
    (0.025f64 / KNUCKLE_Y).atan()
}

/// The cells of a fingertip array (6 × 13 Weiss cells).
pub const TIP_CELLS: usize = WEISS_6X13.cells();
/// Fingertip arrays' frame period, s (**assumed**: 230 Hz, as the PG70's pads).
pub const TACTILE_PERIOD: f64 = 1.0 / 230.0;
/// Fingertip arrays' noise, counts standard deviation (**assumed**).
pub const TACTILE_NOISE: f64 = 3.0;
/// Fingertip arrays' largest reading, counts (12 bits, as the PG70's pads).
pub const TACTILE_MAX_COUNT: f64 = 4095.0;

/// JR3 full scale: force N, torque N·m (**assumed** from the part number 85M35A3).
pub const JR3_FULL_SCALE: [f64; 2] = [200.0, 12.0];
/// JR3 counts at full scale (±16384; jr3_pci.h).
pub const JR3_COUNTS: f64 = 16384.0;
/// How often the JR3's wrench and acceleration are published, s (the control rate).
pub const JR3_PERIOD: f64 = 0.001;
/// JR3 raw sample rate, Hz (8 kHz; jr3_pci.h).
pub const JR3_RAW_RATE: f64 = 8000.0;
/// The JR3's cascaded low-pass cut-offs, Hz (jr3_pci.h).
pub const JR3_FILTERS: [f64; 6] = [500.0, 125.0, 31.25, 7.813, 1.953, 0.4883];
/// Raw-sample noise: force N, torque N·m standard deviation (**assumed**).
pub const JR3_NOISE: [f64; 2] = [0.3, 0.02];
/// The hand's mass below the JR3, kg (**assumed**: the BH8-280's 1.2 kg).
pub const HAND_MASS: f64 = 1.2;
/// Stiffness of a contact between the robot and the world, N/m (**assumed**).
pub const CONTACT_STIFFNESS: f64 = 5000.0;

/// The JR3's wrench: force N, torque N·m, on the sensor in its axes (the tool's).
pub const JR3_WRENCH: Channel<[f64; 6]> = Channel::new("jr3.wrench", "N, N·m (on the sensor, its axes: the tool's)");
/// The JR3's accelerometer, world axes.
pub const JR3_ACCELERATION: Channel<[f64; 3]> = Channel::new("jr3.acceleration", "m/s² (the sensor's, world axes)");
/// The Barrett's three proximal angles, then its spread.
pub const BARRETT_POSITION: Channel<[f64; 4]> = Channel::new("barrett.position", "rad (F1, F2, F3 proximal, spread)");
/// The Barrett's strain gauges ([`STRAIN_ZERO`] at no load, [`STRAIN_COUNTS_PER_NM`]).
pub const BARRETT_STRAIN: Channel<[f64; 3]> = Channel::new("barrett.strain", "counts (F1, F2, F3; ≈ 2000 at no load)");
/// The fingertip arrays' layout.
const TIP_UNIT: &str = "counts (6 × 13, row-major, row 0 at the tip)";
/// F1's fingertip array.
pub const WEISS_F1: Channel<[f64; TIP_CELLS]> = Channel::new("weiss.f1", TIP_UNIT);
/// F2's fingertip array.
pub const WEISS_F2: Channel<[f64; TIP_CELLS]> = Channel::new("weiss.f2", TIP_UNIT);
/// F3's fingertip array.
pub const WEISS_F3: Channel<[f64; TIP_CELLS]> = Channel::new("weiss.f3", TIP_UNIT);
