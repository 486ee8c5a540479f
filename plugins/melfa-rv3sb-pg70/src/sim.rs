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
//!   limits); it takes [`Command::Twist`]. Publishes the tool centre
//!   point's pose (`arm.pose`, world), the joints (`arm.joints`), the flange
//!   in the base frame (`arm.flange_pose`) and the current-residual
//!   estimate of the external wrench at the flange (`arm.wrench`: force N,
//!   torque N·m, world axes, quantised to 5 N / 0.5 N·m with noise; it
//!   includes a held object's load), all at the Mxt cycle of 7.1 ms.
//! - **PG70**: opening 0–68 mm at ≤ 83 mm/s; current-controlled: closing on
//!   an object the jaws push with at most the commanded force (≤ 200 N,
//!   assumed). It takes [`Command::Gripper`] (the jaws' width, speed and
//!   force). Publishes `pg70.opening` (m) and `pg70.force` (N, from the
//!   motor current) at 100 Hz.
//! - **Weiss pads**: 6 × 14 cells of 3.4 mm on each finger, 12-bit counts
//!   (≈ 3500 at 250 kPa), 230 Hz, each cell the contact patch's pressure
//!   over its area, modulated by the object's surface texture so a sliding
//!   object moves the pattern (`weiss.left` at +y, `weiss.right` at −y).
//!
//! **Rates.** Every tick the arm moves (its twist resolved through the
//! damped least squares of its 7.1 ms Mxt cycle, `Arm::set_servo_cycle`).
//! The gripper, what it holds and the free objects are stepped at the
//! pads' frames (230 Hz: every 4 or 5 ticks at 1 kHz), over the time since
//! their last step: each pad image is the contact at its own time; the
//! PG70's state and the wrench see the contact of the last frame (at most
//! 4.3 ms old; the wrench's hand boxes are at the tool's pose of its own
//! time, the jaws as that frame left them). Against stepping every tick,
//! on the pick-and-place over mass × friction (this platform's 192 runs of
//! the README's sweep) not one outcome changed; the grasp ends up to 64 ms
//! sooner (its force loop closes on jaws stepped at the frames) and the
//! later states keep that shift (at most 71 ms).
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
//! gripper holds its last command. Later arm commands are ignored. Every
//! arm command feeds the watchdog, `Command::None` too (which keeps the
//! last twist, as it keeps the gripper's last command); a command of another
//! kind than its actuator takes is an error.

use eima_plugin_api::{
    ARM, Attributes, Channel, ChannelWriter, Command, Component, DriverSetup, GripperCommand, HAND, HardwareDriver,
    Output, Outputs, PluginError, Pose, Provided,
    channels::{
        ARM_FLANGE_POSE, ARM_JOINTS, ARM_LINK_POSES, ARM_POSE, ARM_WRENCH, OBJECT_POSE_VALUES, SIM_OBJECT_POSES,
        link_pose_values,
    },
};
use eima_sim_world::{
    Arm, CellNoise, CommandWatchdog, DISPLAY_PERIOD, GripContact, Obb, PadGeometry, ParallelGrip, Rng, WatchdogState,
    World, due, link_poses, object_poses, place_arm, pose_array, rv3sb, tool_along_flange,
};
use nalgebra::{Isometry3, Point3, Translation3, Vector3, Vector6};

use crate::spec::*;

/// `arm.joints` of the RV-3SB: six joints.
const JOINTS: Channel<[f64; 6]> = ARM_JOINTS.with_len::<6>();
/// `arm.link_poses` of the RV-3SB.
const LINKS: Channel<[f64; link_pose_values(6)]> = ARM_LINK_POSES.with_len::<{ link_pose_values(6) }>();

/// `melfa.sim`'s attributes.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct MelfaSimAttributes {
    /// `sim`: this simulation (the only backend of this build).
    #[attr(choices = ["sim"], default = "sim")]
    pub backend: String,
    /// Lower joint limits (RV-3SB specification).
    #[attr(unit = "rad", range = (-7, 7), default = default_limits()[0])]
    pub joint_min: [f64; 6],
    /// Upper joint limits (RV-3SB specification).
    #[attr(unit = "rad", range = (-7, 7), default = default_limits()[1])]
    pub joint_max: [f64; 6],
    /// Joint speed limits (RV-3SB specification).
    #[attr(unit = "rad/s", range = (0, 20), default = default_limits()[2])]
    pub joint_max_speed: [f64; 6],
    /// Simulated link failure: the devices stop answering at this time (0: never).
    #[attr(unit = "s", range = (0, 1e6), default = 0.0)]
    pub fail_at_s: f64,
    /// Command watchdog: missed 7.1 ms Mxt cycles (the arm channels' period)
    /// after which the arm brakes and goes silent (assumed: 3).
    #[attr(range = (1, 1000), default = WATCHDOG_CYCLES)]
    pub watchdog_cycles: u32,
    /// How fast the tripped watchdog brakes the tool (assumed).
    #[attr(unit = "m/s²", range = (0.1, 100), default = BRAKE_DECELERATION)]
    pub brake_deceleration: f64,
}

/// The simulated RV-3SB, PG70 and Weiss pads (see the module docs).
pub struct MelfaSim {
    limits: [[f64; 6]; 3],
    fail_at: f64,
    q: [f64; 6],
    twist: Vector6<f64>,
    hand: GripperCommand,
    time: f64,
    watchdog: CommandWatchdog,
    out: Published,
    running: Option<Running>,
}

struct Running {
    arm: Arm<6>,
    world: World,
    grip: ParallelGrip,
    contact: Option<GripContact>,
    held: Option<usize>,
    /// The held object's load on the hand and the jaws' opening, as the
    /// last step left them (`None`: no step yet, no wrench).
    load: Option<(Vector3<f64>, f64)>,
    /// The time since the gripper and the world were last stepped, s.
    unstepped: f64,
    tactile: [[f64; WEISS_CELLS]; 2],
    tactile_noise: CellNoise,
    wrench_noise: Rng,
    force_noise: Rng,
    next: [f64; 4],
}

/// The hand's and arm's boxes and joint origins, and the held load, after a step.
#[derive(Debug, Clone, Copy)]
struct WrenchInputs {
    boxes: [Obb; 3],
    origins: [Point3<f64>; 4],
    flange: Point3<f64>,
    grasp: Vector3<f64>,
    load: Vector3<f64>,
}

impl WrenchInputs {
    /// What the current residual sees with the tool at `grasp`, the arm's
    /// joint origins at `origins` (the last is the flange), the jaws
    /// `opening` apart and the held object's `load`: contacts of the hand's
    /// housing and fingers and of the arm's joints with the world, and the load.
    fn new(grasp: &Isometry3<f64>, origins: &[Point3<f64>; 6], opening: f64, load: Vector3<f64>) -> Self {
        let finger_z = 0.5 * (FINGER_LENGTH - (0.5 * WEISS_ROWS as f64 * WEISS_PITCH + FINGER_TIP_BELOW_PAD));
        let finger_half = Vector3::new(
            0.5 * FINGER_SIZE[1],
            0.5 * FINGER_SIZE[0],
            0.5 * (FINGER_LENGTH + 0.5 * WEISS_ROWS as f64 * WEISS_PITCH + FINGER_TIP_BELOW_PAD),
        );
        let finger_y = 0.5 * opening + 0.5 * FINGER_SIZE[0];
        // (Moved by a translation: the boxes turn with the grasp frame, no
        // product of rotations.)
        let in_grasp =
            |x: f64, y: f64, z: f64, half: Vector3<f64>| Obb { pose: grasp * Translation3::new(x, y, z), half };
        let boxes = [
            in_grasp(0.0, 0.0, FINGER_LENGTH + 0.5 * HOUSING_SIZE[2], Vector3::from(HOUSING_SIZE) * 0.5),
            in_grasp(0.0, finger_y, finger_z, finger_half),
            in_grasp(0.0, -finger_y, finger_z, finger_half),
        ];
        let flange = Point3::from(origins[5].coords);
        let origins = [origins[1], origins[2], origins[3], origins[4]];
        WrenchInputs { boxes, origins, flange, grasp: grasp.translation.vector, load }
    }

    /// The wrench at the flange: the contacts with `world` and the load.
    fn wrench(&self, world: &World, held: Option<usize>) -> [f64; 6] {
        let (mut force, mut torque) =
            world.contact_wrench(&self.boxes, &self.origins, held, CONTACT_STIFFNESS, &self.flange);
        force += self.load;
        torque += (self.grasp - self.flange.coords).cross(&self.load);
        [force.x, force.y, force.z, torque.x, torque.y, torque.z]
    }
}

/// The handles of the channels it publishes.
struct Published {
    pose: Output<Pose>,
    joints: Output<[f64; 6]>,
    flange: Output<Pose>,
    wrench: Output<[f64; 6]>,
    opening: Output<f64>,
    force: Output<f64>,
    pads: [Output<[f64; WEISS_CELLS]>; 2],
    links: Output<[f64; link_pose_values(6)]>,
    objects: Output<[f64; OBJECT_POSE_VALUES]>,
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

/// A pose as a pose channel's sample.
fn pose(p: &Isometry3<f64>) -> Pose {
    let [x, y, z, qx, qy, qz, qw] = pose_array(p);
    Pose { position: [x, y, z], orientation: [qx, qy, qz, qw] }
}

/// The error for a command of another kind than `actuator` takes.
fn wrong_kind(actuator: &str, takes: &str, command: &Command) -> PluginError {
    PluginError::new(format!("melfa.sim: the {actuator} takes {takes} commands, not {}", command.kind()))
}

impl Component for MelfaSim {
    const ID: &'static str = "melfa.sim";
    const DOC: &'static str =
        "Simulated Melfa RV-3SB arm, Schunk PG70 gripper and Weiss tactile pads in the shared world.";
    type Attributes = MelfaSimAttributes;
}

impl HardwareDriver for MelfaSim {
    const ACTUATORS: &'static [&'static str] = &[ARM, HAND];
    const PROVIDES: &'static [Provided] = &[
        ARM_POSE.every(MXT_PERIOD),
        JOINTS.every(MXT_PERIOD),
        ARM_FLANGE_POSE.every(MXT_PERIOD),
        ARM_WRENCH.every(MXT_PERIOD),
        PG70_OPENING.every(PG70_STATE_PERIOD),
        PG70_FORCE.every(PG70_STATE_PERIOD),
        WEISS_LEFT.every(WEISS_FRAME_PERIOD),
        WEISS_RIGHT.every(WEISS_FRAME_PERIOD),
        // For display only (recordings draw the scene from them).
        LINKS.every(DISPLAY_PERIOD),
        SIM_OBJECT_POSES.every(DISPLAY_PERIOD),
    ];

    fn build(a: MelfaSimAttributes, outputs: &Outputs) -> Result<Self, PluginError> {
        if (0..6).any(|i| a.joint_min[i] >= a.joint_max[i]) {
            return Err(PluginError::new("every joint_min must be below its joint_max"));
        }
        Ok(Self {
            limits: [a.joint_min, a.joint_max, a.joint_max_speed],
            fail_at: a.fail_at_s,
            q: [0.0; 6],
            twist: Vector6::zeros(),
            hand: GripperCommand { width: PG70_MAX_OPENING, speed: PG70_MAX_SPEED, force: 0.0 },
            time: 0.0,
            watchdog: CommandWatchdog::new(
                MXT_PERIOD,
                f64::from(a.watchdog_cycles),
                a.brake_deceleration,
                BRAKE_ANGULAR_DECELERATION,
            ),
            out: Published {
                pose: outputs.get(ARM_POSE)?,
                joints: outputs.get(JOINTS)?,
                flange: outputs.get(ARM_FLANGE_POSE)?,
                wrench: outputs.get(ARM_WRENCH)?,
                opening: outputs.get(PG70_OPENING)?,
                force: outputs.get(PG70_FORCE)?,
                pads: [outputs.get(WEISS_LEFT)?, outputs.get(WEISS_RIGHT)?],
                links: outputs.get(LINKS)?,
                objects: outputs.get(SIM_OBJECT_POSES)?,
            },
            running: None,
        })
    }

    fn start(&mut self, setup: &DriverSetup) -> Result<(), PluginError> {
        let b = setup.base_pose;
        let (mut arm, q) =
            place_arm(rv3sb, "RV-3SB", b.position, b.orientation, tool(), &self.limits, &setup.home_joints)
                .map_err(PluginError::new)?;
        arm.set_servo_cycle(MXT_PERIOD);
        self.q = q;
        let mut world = World::from_spec(&setup.world).map_err(PluginError::new)?;
        let pad = PadGeometry {
            width: WEISS_COLS as f64 * WEISS_PITCH,
            height: WEISS_ROWS as f64 * WEISS_PITCH,
            stiffness: PAD_STIFFNESS,
            shear_stiffness: None,
        };
        self.running = Some(Running {
            arm,
            grip: ParallelGrip::new(pad, PG70_MAX_OPENING, PG70_MAX_ACCELERATION),
            contact: None,
            held: None,
            load: None,
            unstepped: 0.0,
            tactile: [[0.0; WEISS_CELLS]; 2],
            tactile_noise: CellNoise::new(&mut world.noise_source(), WEISS_NOISE_COUNTS, WEISS_MAX_COUNT),
            wrench_noise: world.noise_source(),
            force_noise: world.noise_source(),
            next: [0.0; 4],
            world,
        });
        Ok(())
    }

    fn command(&mut self, actuator: usize, command: &Command) -> Result<(), PluginError> {
        if !command.is_finite() {
            return Err(PluginError::new(format!("melfa.sim: a non-finite command for actuator {actuator}")));
        }
        match (actuator, command) {
            // Any arm command feeds the watchdog; `none` keeps the last twist.
            (0, Command::Twist(t)) => {
                if self.watchdog.fed() {
                    self.twist =
                        Vector6::new(t.linear[0], t.linear[1], t.linear[2], t.angular[0], t.angular[1], t.angular[2]);
                }
            }
            (0, Command::None) => {
                self.watchdog.fed();
            }
            (0, other) => return Err(wrong_kind(ARM, "twist", other)),
            (1, Command::Gripper(g)) => {
                self.hand = GripperCommand {
                    width: g.width.clamp(0.0, PG70_MAX_OPENING),
                    speed: g.speed.clamp(0.0, PG70_MAX_SPEED),
                    force: g.force.clamp(0.0, PG70_MAX_FORCE),
                };
            }
            (1, Command::None) => {}
            (1, other) => return Err(wrong_kind(HAND, "gripper", other)),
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
        // The gripper and the world are stepped at the pads' frames, over
        // the time since their last step (see the module docs).
        r.unstepped += dt;
        let frame = self.time + 1e-9 >= r.next[2];
        if frame {
            let grasp = r.arm.tool_in_world(&self.q);
            let h = self.hand;
            let (step, held) = r.grip.step(&mut r.world, &grasp, r.unstepped, h.width, h.speed, h.force);
            r.world.step_free(r.unstepped, held);
            r.contact = step.contact;
            r.held = held;
            r.load = Some((step.load, step.opening));
            r.unstepped = 0.0;
        }

        // The pads' images, at their frame rate.
        if frame {
            render_pads(&mut r.tactile, r.contact.as_ref(), &r.world, &mut r.tactile_noise, r.world.noise);
        }
        Ok(())
    }

    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<(), PluginError> {
        let Some(r) = &mut self.running else {
            return Err(PluginError::new("melfa.sim published before it was started"));
        };
        let due = |next: &mut f64, period: f64| due(next, period, time_s);
        if self.fail_at > 0.0 && time_s >= self.fail_at {
            // A dead link: nothing arrives, while the devices keep their
            // cycles (and the pads' frames keep pacing the contact's steps).
            for (next, period) in
                r.next.iter_mut().zip([MXT_PERIOD, PG70_STATE_PERIOD, WEISS_FRAME_PERIOD, DISPLAY_PERIOD])
            {
                due(next, period);
            }
            return Ok(());
        }
        let c = &self.out;
        let noisy = r.world.noise;
        // Braked and stopped after its commands stopped: the arm is silent.
        let arm = !self.watchdog.silent();
        if due(&mut r.next[0], MXT_PERIOD) && arm {
            let (grasp, origins) = r.arm.tool_and_origins(&self.q);
            out.write(c.pose, pose(&grasp), time_s);
            out.write(c.joints, &self.q, time_s);
            out.write(c.flange, pose(&r.arm.flange_in_base(&self.q)), time_s);
            let mut w = r.load.map_or([0.0; 6], |(load, opening)| {
                WrenchInputs::new(&grasp, &origins, opening, load).wrench(&r.world, r.held)
            });
            for (i, v) in w.iter_mut().enumerate() {
                let k = usize::from(i >= 3);
                let noise = if noisy { r.wrench_noise.noise() * WRENCH_NOISE[k] } else { 0.0 };
                *v = quantise(*v + noise, WRENCH_RESOLUTION[k]);
            }
            out.write(c.wrench, &w, time_s);
        }
        if due(&mut r.next[1], PG70_STATE_PERIOD) {
            let force = r.contact.map_or(0.0, |c| c.normal_force);
            let noise = if noisy { r.force_noise.noise() * PG70_FORCE_NOISE } else { 0.0 };
            out.write(c.opening, r.grip.opening(), time_s);
            out.write(c.force, (force + noise).max(0.0), time_s);
        }
        if due(&mut r.next[2], WEISS_FRAME_PERIOD) {
            for (pad, image) in c.pads.iter().zip(&r.tactile) {
                out.write(*pad, image, time_s);
            }
        }
        if due(&mut r.next[3], DISPLAY_PERIOD) {
            if arm {
                let mut links = [0.0; link_pose_values(6)];
                link_poses(&r.arm, &self.q, &mut links);
                out.write(c.links, &links, time_s);
            }
            let mut objects = [0.0; OBJECT_POSE_VALUES];
            object_poses(&r.world, &mut objects);
            out.write(c.objects, &objects, time_s);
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

#[cfg(test)]
mod tests {
    use eima_plugin_api::{FingersCommand, Twist};

    use super::*;

    fn sim() -> MelfaSim {
        MelfaSim::build(MelfaSimAttributes::defaults().unwrap(), &Outputs::new(MelfaSim::ID, MelfaSim::PROVIDES))
            .unwrap()
    }

    /// The gripper is stepped at the pads' frames and nowhere else: closing,
    /// its opening changes exactly on the ticks whose publish writes a pad
    /// frame (every 4 or 5 ticks of 1 ms).
    #[test]
    fn the_gripper_is_stepped_at_the_pads_frames() {
        use eima_plugin_api::ChannelSlot;
        use eima_sim_world::WorldSpec;
        let mut s = sim();
        s.start(&DriverSetup {
            control_dt_s: 1e-3,
            base_pose: Pose::IDENTITY,
            home_joints: vec![0.0, -0.3665, 0.5760, 0.0, 1.3614, 0.0].into(),
            world: WorldSpec { seed: 1, noise: false, objects: Vec::new().into(), obstacles: Vec::new().into() },
        })
        .unwrap();
        let mut offset = 0;
        let slots: Vec<ChannelSlot> = (MelfaSim::PROVIDES.iter().enumerate())
            .map(|(i, p)| {
                offset += p.len;
                ChannelSlot { index: i as u32, offset: offset - p.len, len: p.len }
            })
            .collect();
        let pad = MelfaSim::PROVIDES.iter().position(|p| p.name == WEISS_LEFT.id().name).unwrap();
        let (mut data, mut stamps) = (vec![0.0; offset as usize], vec![f64::NAN; slots.len()]);
        s.publish(0.0, &mut ChannelWriter::new(&mut data, &mut stamps, &slots)).unwrap();
        s.command(1, &GripperCommand { width: 0.0, speed: PG70_MAX_SPEED, force: 50.0 }.into()).unwrap();
        let (mut frames, mut moves) = (Vec::new(), Vec::new());
        for k in 1..=200 {
            let before = s.running.as_ref().unwrap().grip.opening();
            s.command(0, &Twist::ZERO.into()).unwrap();
            s.advance(1e-3).unwrap();
            let time = k as f64 * 1e-3;
            let stamp = stamps[pad];
            s.publish(time, &mut ChannelWriter::new(&mut data, &mut stamps, &slots)).unwrap();
            if stamps[pad] != stamp {
                frames.push(k);
            }
            if s.running.as_ref().unwrap().grip.opening() != before {
                moves.push(k);
            }
        }
        assert_eq!(moves, frames, "the jaws move on the pads' frames only");
        let gaps: Vec<usize> = frames.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(gaps.iter().all(|g| *g == 4 || *g == 5), "{gaps:?}");
        assert_eq!(frames.len(), 46, "200 ms of 230 Hz frames");
    }

    #[test]
    fn the_joint_limits_default_to_the_arms_and_the_watchdog_counts_cycles() {
        let a = MelfaSimAttributes::defaults().unwrap();
        assert_eq!([a.joint_min, a.joint_max, a.joint_max_speed], default_limits());
        assert_eq!(a.watchdog_cycles, 3);
    }

    #[test]
    fn each_actuator_takes_its_kind_and_none_keeps_the_last() {
        let mut s = sim();
        let grip = GripperCommand { width: 0.03, speed: 0.05, force: 250.0 };
        s.command(1, &grip.into()).unwrap();
        s.command(1, &Command::None).unwrap();
        assert_eq!(s.hand, GripperCommand { force: PG70_MAX_FORCE, ..grip }, "clamped, and kept");
        s.command(0, &Twist::linear([0.1, 0.0, 0.0]).into()).unwrap();
        s.command(0, &Command::None).unwrap();
        assert_eq!(s.twist, Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0));
        let e = s.command(1, &Twist::ZERO.into()).unwrap_err();
        assert_eq!(e.message.as_str(), "melfa.sim: the hand takes gripper commands, not twist");
        let e = s.command(0, &FingersCommand::default().into()).unwrap_err();
        assert_eq!(e.message.as_str(), "melfa.sim: the arm takes twist commands, not fingers");
        assert!(s.command(1, &GripperCommand { width: f64::NAN, ..grip }.into()).is_err());
    }
}
