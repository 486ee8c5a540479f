//! Every figure of the platform, in one place, with its source
//! (`PLATFORMS.md`) or marked **assumed** where no public figure was found,
//! so a person with the datasheet can correct it here; and the platform's
//! own sensor channels (the arm's are the well-known
//! [`eima_plugin_api::channels`]).

use eima_plugin_api::Channel;

/// PG70 total opening, m (0–68 mm; schunk_description, RobWork MAXPOS).
pub const PG70_MAX_OPENING: f64 = 0.068;
/// PG70 jaw speed, m/s (≤ 83 mm/s; schunk_grippers), applied to the
/// opening: whether the figure is per finger (the opening then closing at
/// twice it) is not said; the slower reading is used.
pub const PG70_MAX_SPEED: f64 = 0.083;
/// PG70 jaw acceleration, m/s² (≤ 320 mm/s²; schunk_grippers), applied to the opening.
pub const PG70_MAX_ACCELERATION: f64 = 0.32;
/// PG70 largest grip force per jaw, N (**assumed**: 200 N).
pub const PG70_MAX_FORCE: f64 = 200.0;
/// How often the gripper's state (position, force from the motor current)
/// is read over RS-232 (`GET_STATE`), s (**assumed**: 100 Hz).
pub const PG70_STATE_PERIOD: f64 = 0.01;
/// Standard deviation of the force read from the motor current, N (**assumed**).
pub const PG70_FORCE_NOISE: f64 = 0.5;
/// The PG70's opening between the jaws, every [`PG70_STATE_PERIOD`].
pub const PG70_OPENING: Channel<f64> = Channel::new("pg70.opening", "m");
/// The PG70's grip force, from the motor current, every [`PG70_STATE_PERIOD`].
pub const PG70_FORCE: Channel<f64> = Channel::new("pg70.force", "N");

/// Finger length below the gripper housing, m (**assumed**: 0.12 m).
pub const FINGER_LENGTH: f64 = 0.12;
/// How far a finger reaches below its pad's lower edge, m (**assumed**).
pub const FINGER_TIP_BELOW_PAD: f64 = 0.006;
/// Finger thickness (across the grip) and width, m (**assumed**).
pub const FINGER_SIZE: [f64; 2] = [0.010, 0.024];
/// Housing size x y z, m (**assumed**, about the PG70's).
pub const HOUSING_SIZE: [f64; 3] = [0.080, 0.090, 0.100];
/// The tool centre point (midway between the pad centres) below the flange, m.
pub const TOOL_OFFSET: f64 = FINGER_LENGTH + HOUSING_SIZE[2];

/// Weiss pad cells: rows along the finger (grasp-frame z), columns across it (x).
pub const WEISS_ROWS: usize = 14;
/// See [`WEISS_ROWS`].
pub const WEISS_COLS: usize = 6;
/// Cells per pad (6 × 14; schunk_simulated_tactile_sensors).
pub const WEISS_CELLS: usize = WEISS_ROWS * WEISS_COLS;
/// Cell pitch, m (**assumed**: 3.4 mm).
pub const WEISS_PITCH: f64 = 0.0034;
/// Pressure at full scale, Pa (250 kPa, data sheet).
pub const WEISS_FULL_SCALE_PA: f64 = 250e3;
/// Counts at full scale (12-bit output, ≈ 3500 at full scale; framemanager.cpp).
pub const WEISS_COUNTS_AT_FULL_SCALE: f64 = 3500.0;
/// The largest count (12 bits).
pub const WEISS_MAX_COUNT: f64 = 4095.0;
/// Frame period, s (**assumed**: 230 Hz).
pub const WEISS_FRAME_PERIOD: f64 = 1.0 / 230.0;
/// Per-cell noise, counts standard deviation (**assumed**).
pub const WEISS_NOISE_COUNTS: f64 = 3.0;
/// The left pad's image (at +y), every [`WEISS_FRAME_PERIOD`].
pub const WEISS_LEFT: Channel<[f64; WEISS_CELLS]> = Channel::new("weiss.left", WEISS_UNIT);
/// The right pad's image (at −y), every [`WEISS_FRAME_PERIOD`].
pub const WEISS_RIGHT: Channel<[f64; WEISS_CELLS]> = Channel::new("weiss.right", WEISS_UNIT);
/// The unit and layout of a pad's image.
const WEISS_UNIT: &str = "counts (6 × 14, row-major, row 0 at the tip)";
/// Pad stiffness: grip force per metre of squeeze, N/m (**assumed**: the
/// elastomer gives 0.5 mm at 10 N).
pub const PAD_STIFFNESS: f64 = 2.0e4;

/// The RV-3SB's real-time external interface (Mxt) cycle, s: its pose,
/// joints and current-based wrench estimate arrive at this period.
pub const MXT_PERIOD: f64 = 0.0071;
/// Resolution of the current-residual wrench estimate, N and N·m (**assumed**).
pub const WRENCH_RESOLUTION: [f64; 2] = [5.0, 0.5];
/// Noise of the wrench estimate, N and N·m standard deviation (**assumed**).
pub const WRENCH_NOISE: [f64; 2] = [2.0, 0.2];
/// Stiffness of a contact between the robot and the world, N/m (**assumed**).
pub const CONTACT_STIFFNESS: f64 = 5000.0;

/// The pads' layout and scale, for reading their images (`eima-sensing`).
pub const WEISS_PAD: eima_sensing::TactileArray = eima_sensing::WEISS_6X14;

/// The centre of cell `index` (row-major, row 0 nearest the fingertip) on
/// its pad, grasp-frame x and z, m.
#[inline]
pub fn cell_center(index: usize) -> [f64; 2] {
    WEISS_PAD.cell_center(index)
}

/// Missed Mxt command cycles after which the arm brakes and stops answering
/// (**assumed**: 3, as the PA-10's servo; Mitsubishi's real-time external
/// control stops the robot when its packets stop, after a timeout the
/// documentation available here does not give).
pub const WATCHDOG_CYCLES: u32 = 3;
/// How fast the braking arm slows the tool, m/s² (**assumed**).
pub const BRAKE_DECELERATION: f64 = 5.0;
/// How fast the braking arm slows the tool's rotation, rad/s² (**assumed**).
pub const BRAKE_ANGULAR_DECELERATION: f64 = 10.0;
