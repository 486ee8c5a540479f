//! `melfa.sim`: the platform's simulation backend: the RV-3SB arm, the PG70
//! gripper and its two Weiss pads in the shared world (`eima-sim-world`).
//!
//! One driver stands for the three devices because they share one physical
//! world (the object the pads feel is the one the arm carries) and the
//! lockstep clock advances them together; each device keeps its own
//! channels, rate, resolution and noise, as on the real platform, where
//! they would be three hardware drivers (Mxt Ethernet, RS-232, USB).
//!
//! - **RV-3SB**: DH kinematics of PLATFORMS.md, joint position and speed
//!   limits (the `joint_*` attributes), the common Cartesian velocity
//!   interface by damped least squares (it slows near singularities and
//!   limits). Publishes the tool centre point's pose (`arm.pose`, world),
//!   the joints (`arm.joints`), the flange in the base frame
//!   (`arm.flange_pose`) and the current-residual estimate of the external
//!   wrench at the flange (`arm.wrench`: force N, torque N·m, world axes,
//!   quantised to 5 N / 0.5 N·m with noise; it includes a held object's
//!   load), all at the Mxt cycle of 7.1 ms.
//! - **PG70**: opening 0–68 mm at ≤ 83 mm/s; current-controlled: closing on
//!   an object the jaws push with at most the commanded force (≤ 200 N,
//!   assumed). Command `[opening m, force N, speed m/s]`. Publishes
//!   `pg70.opening` (m) and `pg70.force` (N, from the motor current) at 100 Hz.
//! - **Weiss pads**: 6 × 14 cells of 3.4 mm on each finger, 12-bit counts
//!   (≈ 3500 at 250 kPa), 230 Hz, each cell the contact patch's pressure
//!   over its area, modulated by the object's surface texture so a sliding
//!   object moves the pattern (`weiss.left` at +y, `weiss.right` at −y).
//!
//! The grasp frame (the tool centre point) is the flange turned half a turn
//! about x and moved [`TOOL_OFFSET`] along the approach: its identity
//! orientation is the top-down grasp, fingers closing along the world's y.
//!
//! Attribute `fail_at_s` (> 0) makes the simulated devices stop answering at
//! that time, as a dead link would: the channels go stale and the runtime
//! raises `hardware_failure`.
//!
//! The arm has a command watchdog (`eima_sim_world::CommandWatchdog`; the
//! driver contract): when no arm command has arrived for `watchdog_cycles`
//! Mxt cycles (3, assumed), it brakes the tool to a stop at
//! `brake_deceleration` (assumed) and stops answering: its channels
//! (`arm.*`) go stale and the runtime raises `hardware_failure`. The
//! gripper holds its last command. Later arm commands are ignored.

use eima_plugin_api::{
    ActuatorCommand, AttrSpec, AttributeSet, ChannelWriter, Component, ComponentDescriptor, DriverSetup,
    HardwareDriver, PluginError,
};
use eima_sim_world::{
    Arm, CellNoise, CommandWatchdog, DISPLAY_PERIOD, GripContact, LINK_POSES_UNIT, OBJECT_POSE_VALUES,
    OBJECT_POSES_UNIT, Obb, PadGeometry, ParallelGrip, Rng, WatchdogState, World, due, link_pose_values, link_poses,
    object_poses, place_arm, pose_array, rv3sb, tool_along_flange, world_from_json,
};
use nalgebra::{Isometry3, Point3, Vector3, Vector6};

use crate::spec::*;

/// The simulated RV-3SB, PG70 and Weiss pads (see the module docs).
pub struct MelfaSim {
    limits: [[f64; 6]; 3],
    fail_at: f64,
    q: [f64; 6],
    twist: Vector6<f64>,
    hand: [f64; 3],
    time: f64,
    watchdog: CommandWatchdog,
    running: Option<Running>,
}

struct Running {
    arm: Arm<6>,
    world: World,
    grip: ParallelGrip,
    contact: Option<GripContact>,
    held: Option<usize>,
    wrench: [f64; 6],
    tactile: [[f64; WEISS_CELLS]; 2],
    tactile_noise: CellNoise,
    wrench_noise: Rng,
    force_noise: Rng,
    next: [f64; 4],
}

/// Channel indices, in the order of `provides`.
mod ch {
    pub const POSE: usize = 0;
    pub const JOINTS: usize = 1;
    pub const FLANGE: usize = 2;
    pub const WRENCH: usize = 3;
    pub const OPENING: usize = 4;
    pub const FORCE: usize = 5;
    pub const LEFT: usize = 6;
    pub const RIGHT: usize = 7;
    pub const LINKS: usize = 8;
    pub const OBJECTS: usize = 9;
}

fn default_limits() -> [[f64; 6]; 3] {
    rv3sb(Isometry3::identity(), Isometry3::identity()).limit_table()
}

/// The tool centre point in the flange frame.
pub fn tool() -> Isometry3<f64> {
    tool_along_flange(TOOL_OFFSET)
}

fn quantise(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

impl Component for MelfaSim {
    const ID: &'static str = "melfa.sim";

    fn descriptor() -> ComponentDescriptor {
        let [min, max, speed] = default_limits();
        ComponentDescriptor::driver(Self::ID, &["arm", "hand"])
            .doc("Simulated Melfa RV-3SB arm, Schunk PG70 gripper and Weiss tactile pads in the shared world.")
            .provides("arm.pose", 7, MXT_PERIOD, "m, quaternion (tool centre point, world)")
            .provides("arm.joints", 6, MXT_PERIOD, "rad")
            .provides("arm.flange_pose", 7, MXT_PERIOD, "m, quaternion (flange, base frame)")
            .provides("arm.wrench", 6, MXT_PERIOD, "N, N·m (external, at the flange, world axes)")
            .provides("pg70.opening", 1, PG70_STATE_PERIOD, "m")
            .provides("pg70.force", 1, PG70_STATE_PERIOD, "N")
            .provides(
                "weiss.left",
                WEISS_CELLS as u32,
                WEISS_FRAME_PERIOD,
                "counts (6 × 14, row-major, row 0 at the tip)",
            )
            .provides(
                "weiss.right",
                WEISS_CELLS as u32,
                WEISS_FRAME_PERIOD,
                "counts (6 × 14, row-major, row 0 at the tip)",
            )
            // For display only (recordings draw the scene from them); no
            // condition reads them.
            .provides("arm.link_poses", link_pose_values(6) as u32, DISPLAY_PERIOD, LINK_POSES_UNIT)
            .provides("sim.object_poses", OBJECT_POSE_VALUES as u32, DISPLAY_PERIOD, OBJECT_POSES_UNIT)
            .attribute(
                AttrSpec::text("backend")
                    .doc("`sim`: this simulation (the only backend of this build).")
                    .default_value(eima_plugin_api::AttrValue::Text("sim".into())),
            )
            .attribute(
                AttrSpec::vector("joint_min", "rad", 6)
                    .doc("Lower joint limits (RV-3SB specification).")
                    .range(-7.0, 7.0)
                    .default_vector(&min),
            )
            .attribute(
                AttrSpec::vector("joint_max", "rad", 6)
                    .doc("Upper joint limits (RV-3SB specification).")
                    .range(-7.0, 7.0)
                    .default_vector(&max),
            )
            .attribute(
                AttrSpec::vector("joint_max_speed", "rad/s", 6)
                    .doc("Joint speed limits (RV-3SB specification).")
                    .range(0.0, 20.0)
                    .default_vector(&speed),
            )
            .attribute(
                AttrSpec::number("fail_at_s", "s")
                    .doc("Simulated link failure: the devices stop answering at this time (0: never).")
                    .range(0.0, 1e6)
                    .default_number(0.0),
            )
            .attribute(
                AttrSpec::number("watchdog_cycles", "")
                    .doc("Command watchdog: missed 7.1 ms Mxt cycles (the arm channels' period) after which the arm brakes and goes silent (assumed: 3).")
                    .range(1.0, 1000.0)
                    .default_number(WATCHDOG_CYCLES),
            )
            .attribute(
                AttrSpec::number("brake_deceleration", "m/s²")
                    .doc("How fast the tripped watchdog brakes the tool (assumed).")
                    .range(0.1, 100.0)
                    .default_number(BRAKE_DECELERATION),
            )
    }
}

impl HardwareDriver for MelfaSim {
    fn build(a: &AttributeSet) -> Result<Self, PluginError> {
        let backend = a.text("backend")?;
        if backend != "sim" {
            return Err(PluginError::new(format!(
                "backend `{backend}` is not in this build of melfa.sim; only `sim` is (the hardware drivers are separate)"
            )));
        }
        let mut limits = [[0.0; 6]; 3];
        for (row, name) in limits.iter_mut().zip(["joint_min", "joint_max", "joint_max_speed"]) {
            row.copy_from_slice(a.vector(name)?);
        }
        if (0..6).any(|i| limits[0][i] >= limits[1][i]) {
            return Err(PluginError::new("every joint_min must be below its joint_max"));
        }
        Ok(Self {
            limits,
            fail_at: a.number("fail_at_s")?,
            q: [0.0; 6],
            twist: Vector6::zeros(),
            hand: [PG70_MAX_OPENING, 0.0, PG70_MAX_SPEED],
            time: 0.0,
            watchdog: CommandWatchdog::new(
                MXT_PERIOD,
                a.number("watchdog_cycles")?,
                a.number("brake_deceleration")?,
                BRAKE_ANGULAR_DECELERATION,
            ),
            running: None,
        })
    }

    fn start(&mut self, setup: &DriverSetup) -> Result<(), PluginError> {
        let b = setup.base_pose;
        let (arm, q) = place_arm(rv3sb, "RV-3SB", b.position, b.orientation, tool(), &self.limits, &setup.home_joints)
            .map_err(PluginError::new)?;
        self.q = q;
        let mut world = world_from_json(setup.world_json.as_str()).map_err(PluginError::new)?;
        let pad = PadGeometry {
            width: WEISS_COLS as f64 * WEISS_PITCH,
            height: WEISS_ROWS as f64 * WEISS_PITCH,
            stiffness: PAD_STIFFNESS,
        };
        self.running = Some(Running {
            arm,
            grip: ParallelGrip::new(pad, PG70_MAX_OPENING, PG70_MAX_ACCELERATION),
            contact: None,
            held: None,
            wrench: [0.0; 6],
            tactile: [[0.0; WEISS_CELLS]; 2],
            tactile_noise: CellNoise::new(&mut world.noise_source(), WEISS_NOISE_COUNTS, WEISS_MAX_COUNT),
            wrench_noise: world.noise_source(),
            force_noise: world.noise_source(),
            next: [0.0; 4],
            world,
        });
        Ok(())
    }

    fn command(&mut self, actuator: usize, command: &ActuatorCommand) -> Result<(), PluginError> {
        if !command.is_finite() {
            return Err(PluginError::new(format!("melfa.sim: a non-finite command for actuator {actuator}")));
        }
        match actuator {
            0 => {
                if self.watchdog.fed() {
                    let t = command.twist();
                    self.twist =
                        Vector6::new(t.linear[0], t.linear[1], t.linear[2], t.angular[0], t.angular[1], t.angular[2]);
                }
            }
            1 => {
                let v = command.as_slice();
                if let Some(&o) = v.first() {
                    self.hand[0] = o.clamp(0.0, PG70_MAX_OPENING);
                }
                if let Some(&f) = v.get(1) {
                    self.hand[1] = f.clamp(0.0, PG70_MAX_FORCE);
                }
                if let Some(&s) = v.get(2) {
                    self.hand[2] = s.clamp(0.0, PG70_MAX_SPEED);
                }
            }
            _ => {
                return Err(PluginError::new(format!(
                    "melfa.sim drives actuators 0 (arm) and 1 (hand), not {actuator}"
                )));
            }
        }
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<(), PluginError> {
        let Some(r) = &mut self.running else {
            return Err(PluginError::new("melfa.sim was advanced before it was started"));
        };
        self.time += dt;
        if self.watchdog.advance(dt, &mut self.twist) != WatchdogState::Stopped {
            r.arm.velocity_step(&mut self.q, &self.twist, dt);
        }
        let (grasp, origins) = r.arm.tool_and_origins(&self.q);
        let (step, held) = r.grip.step(&mut r.world, &grasp, dt, self.hand[0], self.hand[2], self.hand[1]);
        r.world.step_free(dt, held);
        r.contact = step.contact;
        r.held = held;

        // What the current residual sees: contacts of the hand's housing
        // and fingers and of the arm's joints with the world, and the held
        // object's load.
        let opening = step.opening;
        let finger_z = 0.5 * (FINGER_LENGTH - (0.5 * WEISS_ROWS as f64 * WEISS_PITCH + FINGER_TIP_BELOW_PAD));
        let finger_half = Vector3::new(
            0.5 * FINGER_SIZE[1],
            0.5 * FINGER_SIZE[0],
            0.5 * (FINGER_LENGTH + 0.5 * WEISS_ROWS as f64 * WEISS_PITCH + FINGER_TIP_BELOW_PAD),
        );
        let finger_y = 0.5 * opening + 0.5 * FINGER_SIZE[0];
        let in_grasp =
            |x: f64, y: f64, z: f64, half: Vector3<f64>| Obb { pose: grasp * Isometry3::translation(x, y, z), half };
        let boxes = [
            in_grasp(0.0, 0.0, FINGER_LENGTH + 0.5 * HOUSING_SIZE[2], Vector3::from(HOUSING_SIZE) * 0.5),
            in_grasp(0.0, finger_y, finger_z, finger_half),
            in_grasp(0.0, -finger_y, finger_z, finger_half),
        ];
        let flange = Point3::from(origins[5].coords);
        let (mut force, mut torque) = r.world.contact_wrench(&boxes, &origins[1..5], held, CONTACT_STIFFNESS, &flange);
        force += step.load;
        torque += (grasp.translation.vector - flange.coords).cross(&step.load);
        r.wrench = [force.x, force.y, force.z, torque.x, torque.y, torque.z];

        // The pads' images, at their frame rate.
        if self.time + 1e-9 >= r.next[2] {
            render_pads(&mut r.tactile, r.contact.as_ref(), &r.world, &mut r.tactile_noise, r.world.noise);
        }
        Ok(())
    }

    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<(), PluginError> {
        if self.fail_at > 0.0 && time_s >= self.fail_at {
            return Ok(());
        }
        let Some(r) = &mut self.running else {
            return Err(PluginError::new("melfa.sim published before it was started"));
        };
        let due = |next: &mut f64, period: f64| due(next, period, time_s);
        let noisy = r.world.noise;
        // Braked and stopped after its commands stopped: the arm is silent.
        let arm = !self.watchdog.silent();
        if due(&mut r.next[0], MXT_PERIOD) && arm {
            let grasp = r.arm.tool_in_world(&self.q);
            out.write(ch::POSE, &pose_array(&grasp), time_s);
            out.write(ch::JOINTS, &self.q, time_s);
            out.write(ch::FLANGE, &pose_array(&r.arm.flange_in_base(&self.q)), time_s);
            let mut w = r.wrench;
            for (i, v) in w.iter_mut().enumerate() {
                let k = usize::from(i >= 3);
                let noise = if noisy { r.wrench_noise.noise() * WRENCH_NOISE[k] } else { 0.0 };
                *v = quantise(*v + noise, WRENCH_RESOLUTION[k]);
            }
            out.write(ch::WRENCH, &w, time_s);
        }
        if due(&mut r.next[1], PG70_STATE_PERIOD) {
            let force = r.contact.map_or(0.0, |c| c.normal_force);
            let noise = if noisy { r.force_noise.noise() * PG70_FORCE_NOISE } else { 0.0 };
            out.write(ch::OPENING, &[r.grip.opening()], time_s);
            out.write(ch::FORCE, &[(force + noise).max(0.0)], time_s);
        }
        if due(&mut r.next[2], WEISS_FRAME_PERIOD) {
            out.write(ch::LEFT, &r.tactile[0], time_s);
            out.write(ch::RIGHT, &r.tactile[1], time_s);
        }
        if due(&mut r.next[3], DISPLAY_PERIOD) {
            if arm {
                let mut links = [0.0; link_pose_values(6)];
                link_poses(&r.arm, &self.q, &mut links);
                out.write(ch::LINKS, &links, time_s);
            }
            let mut objects = [0.0; OBJECT_POSE_VALUES];
            object_poses(&r.world, &mut objects);
            out.write(ch::OBJECTS, &objects, time_s);
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        self.twist = Vector6::zeros();
        Ok(())
    }
}

/// Where on the object's surface the right pad's texture starts, relative to
/// the left's (the two pads touch opposite sides), m.
const RIGHT_PAD_SURFACE_OFFSET: f64 = 0.031;

/// Renders both pads' cells from the contact: the patch's mean pressure
/// times each cell's covered fraction and the surface texture under it,
/// in counts, with noise, rounded and clamped to 12 bits.
fn render_pads(
    out: &mut [[f64; WEISS_CELLS]; 2],
    contact: Option<&GripContact>,
    world: &World,
    noise: &mut CellNoise,
    noisy: bool,
) {
    for (side, cells) in out.iter_mut().enumerate() {
        // The texture under each row (it varies along the object's height only).
        let mut texture = [1.0; WEISS_ROWS];
        if let Some(c) = contact {
            let first = cell_center(0)[1] - c.object_z + side as f64 * RIGHT_PAD_SURFACE_OFFSET;
            world.objects[c.object].texture_rows(first, WEISS_PITCH, &mut texture);
        }
        let cover = |centre: f64, lo: f64, hi: f64| {
            let a = (centre - 0.5 * WEISS_PITCH).max(lo);
            let b = (centre + 0.5 * WEISS_PITCH).min(hi);
            ((b - a) / WEISS_PITCH).max(0.0)
        };
        for (row, row_cells) in cells.chunks_exact_mut(WEISS_COLS).enumerate() {
            // How much of the row the contact covers along the pad.
            let z = cell_center(row * WEISS_COLS)[1];
            let along =
                contact.map_or(0.0, |c| cover(z, c.center[1] - c.half_extent[1], c.center[1] + c.half_extent[1]));
            let Some(c) = contact.filter(|_| along > 0.0) else {
                noise.unloaded(row_cells, noisy); // (most rows: off the contact)
                continue;
            };
            for (col, cell) in row_cells.iter_mut().enumerate() {
                let x = cell_center(col)[0];
                let fx = cover(x, c.center[0] - c.half_extent[0], c.center[0] + c.half_extent[0]);
                let mut counts = 0.0;
                if fx > 0.0 {
                    let area = 4.0 * c.half_extent[0] * c.half_extent[1];
                    let pressure = c.normal_force / area * texture[row];
                    counts = pressure / WEISS_FULL_SCALE_PA * WEISS_COUNTS_AT_FULL_SCALE * fx * along;
                }
                *cell = noise.cell(counts, noisy);
            }
        }
    }
}
