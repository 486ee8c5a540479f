//! `pa10.sim`: the platform's simulation backend: the PA-10 arm, the JR3
//! at its wrist and the Barrett BH8-280 with fingertip tactile arrays, in
//! the shared world (`eima-sim-world`). One driver, as for the Melfa: the
//! devices share one physical world and one lockstep clock; each keeps its
//! own channels, rate, resolution and noise.
//!
//! - **PA-10**: 7-DOF DH kinematics of PLATFORMS.md, joint and speed
//!   limits (the `joint_*` attributes), the common Cartesian velocity
//!   interface with null-space motion away from the joint limits. Its servo
//!   link has a watchdog like the real one (`eima_sim_world::CommandWatchdog`):
//!   when no arm command has arrived for three 2 ms cycles
//!   (`watchdog_cycles`) the servo brakes the tool to a stop (at
//!   `brake_deceleration`, assumed) and stops answering, and its channels go
//!   stale (`hardware_failure`); it ignores commands from then on.
//!   Publishes `arm.pose`, `arm.joints`, `arm.flange_pose` at the 2 ms cycle.
//! - **JR3**: the wrench the hand and what it holds exert on the sensor
//!   (the held object's load, contacts of the hand with the world, the
//!   hand's own inertia; its weight biased out at start, as the driver's
//!   bias call does), sampled at 8 kHz with noise, low-pass filtered by one
//!   pole at the selected cut-off (`jr3_filter_hz`; the real card cascades
//!   its filters, modelled by the last of the cascade), quantised to ±16384 counts of full
//!   scale and published at the control rate in the sensor's frame (the
//!   tool's axes) as `jr3.wrench`; its accelerometer as `jr3.acceleration`.
//! - **BH8-280**: spread and three fingers with coupled joints and the
//!   breakaway (`eima_sim_world::BarrettHand`). It takes
//!   `Command::Fingers`: each finger moves towards its proximal target at
//!   the command's speed (at most 2 rad/s) and pushes with at most its force
//!   (at most 20 N). Publishes `barrett.position`
//!   (three proximal angles, then the spread) and `barrett.strain` (counts:
//!   ≈ 2000 at no load, ±2000 per N·m about the distal joint) at 250 Hz,
//!   and each fingertip's 6 × 13 Weiss array (`weiss.f1`, `weiss.f2`,
//!   `weiss.f3`) at 230 Hz.
//!
//! **Rates.** Every tick the arm moves (its twist resolved through the
//! damped least squares of its 2 ms servo cycle, `Arm::set_servo_cycle`)
//! and the JR3 feels the hand (the contacts of its palm and fingers,
//! placed at that tick's tool pose and bent as the hand's last step left
//! them; the load it last carried; its inertia). The hand, what it holds
//! and the free objects are stepped every 4
//! ticks at 1 kHz (`hand_step`: as many whole ticks as fit in the hand's
//! own 4 ms cycle, over the time since their last step): the hand's state
//! (250 Hz) is the hand at its own time, a fingertip frame (230 Hz) the
//! hand of at most 3 ms before. Against stepping every tick, on the
//! pick-and-place over mass × friction (this platform's 192 runs of the
//! README's sweep) not one outcome changed; a state change moved by at
//! most 8 ms.
//!
//! `Command::None` changes nothing (the arm keeps its last twist, the hand
//! its last command) and does not feed the watchdog: it is no fresh command.
//! Attribute `fail_at_s` (> 0): from that time the arm's commands no longer
//! reach the servo (a cut link), so its watchdog brakes it.

use eima_plugin_api::{
    ARM, Attributes, ChannelWriter, Command, Component, DriverSetup, HAND, HardwareDriver, Output, Outputs,
    PluginError, Pose, Provided,
    channels::{
        ARM_FLANGE_POSE, ARM_JOINTS, ARM_LINK_POSES, ARM_POSE, OBJECT_POSE_VALUES, SIM_OBJECT_POSES, link_pose_values,
    },
};
use eima_sensing::WEISS_6X13;
use eima_sim_world::{
    Arm, BarrettHand, CellNoise, CommandWatchdog, DISPLAY_PERIOD, HandCommand, HandStep, Obb, Rng, WatchdogState,
    World, due, link_poses, object_poses, pa10, place_arm, pose_array, tool_along_flange,
};
use nalgebra::{Isometry3, Point3, Translation3, Vector3, Vector6};

use crate::spec::*;

/// The values of `arm.link_poses` for the PA-10's 7 joints.
const LINK_POSE_VALUES: usize = link_pose_values(7);

/// The PA-10's limit table: lower limits, upper limits, speed limits.
fn limit_table() -> [[f64; 7]; 3] {
    pa10(Isometry3::identity(), Isometry3::identity()).limit_table()
}

/// The attributes of `pa10.sim`.
#[derive(Attributes, Clone, Debug)]
pub struct Pa10SimAttributes {
    /// `sim`: this simulation (the only backend of this build).
    #[attr(choices = ["sim"], default = "sim")]
    pub backend: String,
    /// Lower joint limits (OpenHRP3 PA10).
    #[attr(unit = "rad", range = (-7, 7), default = limit_table()[0])]
    pub joint_min: [f64; 7],
    /// Upper joint limits (OpenHRP3 PA10).
    #[attr(unit = "rad", range = (-7, 7), default = limit_table()[1])]
    pub joint_max: [f64; 7],
    /// Joint speed limits (assumed, PLATFORMS.md).
    #[attr(unit = "rad/s", range = (0, 20), default = limit_table()[2])]
    pub joint_max_speed: [f64; 7],
    /// The JR3 low-pass cut-off: one of 500, 125, 31.25, 7.813, 1.953, 0.4883.
    #[attr(unit = "Hz", range = (0.4, 501.0), default = 31.25)]
    pub jr3_filter_hz: f64,
    /// Simulated link failure: from this time the arm's commands no longer arrive (0: never).
    #[attr(unit = "s", range = (0, 1e6), default = 0.0)]
    pub fail_at_s: f64,
    /// Command watchdog: missed 2 ms servo cycles (the arm channels' period) after which the servo brakes the arm and goes silent (3, the real servo's).
    #[attr(range = (1, 1000), default = WATCHDOG_CYCLES)]
    pub watchdog_cycles: u32,
    /// How fast the tripped watchdog brakes the tool (assumed).
    #[attr(unit = "m/s²", range = (0.1, 100.0), default = BRAKE_DECELERATION)]
    pub brake_deceleration: f64,
}

/// The simulated PA-10, JR3 and Barrett hand (see the module docs).
pub struct Pa10Sim {
    a: Pa10SimAttributes,
    out: Channels,
    q: [f64; 7],
    twist: Vector6<f64>,
    hand_command: HandCommand,
    time: f64,
    watchdog: CommandWatchdog,
    running: Option<Running>,
}

/// Where `publish` writes each channel.
struct Channels {
    pose: Output<Pose>,
    joints: Output<[f64; 7]>,
    flange: Output<Pose>,
    wrench: Output<[f64; 6]>,
    acceleration: Output<[f64; 3]>,
    position: Output<[f64; 4]>,
    strain: Output<[f64; 3]>,
    tips: [Output<[f64; TIP_CELLS]>; 3],
    links: Output<[f64; LINK_POSE_VALUES]>,
    objects: Output<[f64; OBJECT_POSE_VALUES]>,
}

struct Running {
    arm: Arm<7>,
    world: World,
    hand: BarrettHand,
    step: HandStep,
    tool: Isometry3<f64>,
    true_wrench: [f64; 6],
    filtered: [f64; 6],
    acceleration: Vector3<f64>,
    last_velocity: Option<Vector3<f64>>,
    last_position: Option<Vector3<f64>>,
    tactile: [[f64; TIP_CELLS]; 3],
    tactile_noise: CellNoise,
    jr3_noise: Rng,
    strain_noise: Rng,
    next: [f64; 4],
    /// The JR3 filter over one tick: the tick length it was computed for,
    /// the fraction of the old output kept and the noise gain.
    jr3_tick: (f64, f64, f64),
    /// The time since the hand and the world were last stepped, s.
    unstepped: f64,
}

/// How often the hand and the world are stepped with ticks of `dt`: as many
/// whole ticks as fit in one of the hand's own cycles (its positions and
/// strain gauges are read every 4 ms: every 4 ticks at 1 kHz, at the
/// reads' own times).
fn hand_step(dt: f64) -> f64 {
    // (A hair over: 4 ms over 1 ms ticks is 4 ticks whatever the rounding.)
    (HAND_PERIOD / dt + 1e-9).floor().max(1.0) * dt
}

/// The tool centre point (between the fingertips) in the flange frame.
pub fn tool() -> Isometry3<f64> {
    tool_along_flange(TOOL_OFFSET)
}

/// A pose as a pose channel's sample.
fn sample(p: &Isometry3<f64>) -> Pose {
    let [x, y, z, qx, qy, qz, qw] = pose_array(p);
    Pose { position: [x, y, z], orientation: [qx, qy, qz, qw] }
}

impl Component for Pa10Sim {
    const ID: &'static str = "pa10.sim";
    const DOC: &'static str =
        "Simulated Mitsubishi PA-10 arm, JR3 wrist force/torque sensor and Barrett BH8-280 hand in the shared world.";
    type Attributes = Pa10SimAttributes;
}

impl HardwareDriver for Pa10Sim {
    const ACTUATORS: &'static [&'static str] = &[ARM, HAND];
    const PROVIDES: &'static [Provided] = &[
        ARM_POSE.every(SERVO_PERIOD),
        ARM_JOINTS.with_len::<7>().every(SERVO_PERIOD),
        ARM_FLANGE_POSE.every(SERVO_PERIOD),
        JR3_WRENCH.every(JR3_PERIOD),
        JR3_ACCELERATION.every(JR3_PERIOD),
        BARRETT_POSITION.every(HAND_PERIOD),
        BARRETT_STRAIN.every(HAND_PERIOD),
        WEISS_F1.every(TACTILE_PERIOD),
        WEISS_F2.every(TACTILE_PERIOD),
        WEISS_F3.every(TACTILE_PERIOD),
        // For display only (recordings draw the scene from them).
        ARM_LINK_POSES.with_len::<LINK_POSE_VALUES>().every(DISPLAY_PERIOD),
        SIM_OBJECT_POSES.every(DISPLAY_PERIOD),
    ];

    fn build(a: Pa10SimAttributes, outputs: &Outputs) -> Result<Self, PluginError> {
        if (0..7).any(|i| a.joint_min[i] >= a.joint_max[i]) {
            return Err(PluginError::new("every joint_min must be below its joint_max"));
        }
        let filter_hz = a.jr3_filter_hz;
        if !JR3_FILTERS.iter().any(|f| (f - filter_hz).abs() < 1e-3) {
            return Err(PluginError::new(format!(
                "jr3_filter_hz {filter_hz} is not one of the JR3's cut-offs {JR3_FILTERS:?}"
            )));
        }
        let out = Channels {
            pose: outputs.get(ARM_POSE)?,
            joints: outputs.get(ARM_JOINTS.with_len())?,
            flange: outputs.get(ARM_FLANGE_POSE)?,
            wrench: outputs.get(JR3_WRENCH)?,
            acceleration: outputs.get(JR3_ACCELERATION)?,
            position: outputs.get(BARRETT_POSITION)?,
            strain: outputs.get(BARRETT_STRAIN)?,
            tips: [outputs.get(WEISS_F1)?, outputs.get(WEISS_F2)?, outputs.get(WEISS_F3)?],
            links: outputs.get(ARM_LINK_POSES.with_len())?,
            objects: outputs.get(SIM_OBJECT_POSES)?,
        };
        let watchdog = CommandWatchdog::new(
            SERVO_PERIOD,
            f64::from(a.watchdog_cycles),
            a.brake_deceleration,
            BRAKE_ANGULAR_DECELERATION,
        );
        Ok(Self {
            a,
            out,
            q: [0.0; 7],
            twist: Vector6::zeros(),
            hand_command: HandCommand {
                spread: 0.0,
                targets: [0.0; 3],
                speed: FINGER_SPEED,
                force_limits: [FINGER_MAX_FORCE; 3],
            },
            time: 0.0,
            watchdog,
            running: None,
        })
    }

    fn start(&mut self, setup: &DriverSetup) -> Result<(), PluginError> {
        let b = setup.base_pose;
        let limits = [self.a.joint_min, self.a.joint_max, self.a.joint_max_speed];
        let (mut arm, q) = place_arm(pa10, "PA-10", b.position, b.orientation, tool(), &limits, &setup.home_joints)?;
        arm.set_servo_cycle(SERVO_PERIOD);
        self.q = q;
        let mut world = World::from_spec(&setup.world)?;
        self.running = Some(Running {
            tool: arm.tool_in_world(&self.q),
            arm,
            hand: BarrettHand::new(barrett_geometry()),
            step: HandStep { held: None, load: Vector3::zeros(), sliding: false, object_z: 0.0 },
            true_wrench: [0.0; 6],
            filtered: [0.0; 6],
            acceleration: Vector3::zeros(),
            last_velocity: None,
            last_position: None,
            tactile: [[0.0; TIP_CELLS]; 3],
            tactile_noise: CellNoise::new(&mut world.noise_source(), TACTILE_NOISE, TACTILE_MAX_COUNT),
            jr3_noise: world.noise_source(),
            strain_noise: world.noise_source(),
            next: [0.0; 4],
            jr3_tick: (f64::NAN, 0.0, 0.0),
            unstepped: 0.0,
            world,
        });
        Ok(())
    }

    fn command(&mut self, actuator: usize, command: &Command) -> Result<(), PluginError> {
        if !command.is_finite() {
            return Err(PluginError::new(format!("pa10.sim: a non-finite command for actuator {actuator}")));
        }
        match (actuator, command) {
            (0 | 1, Command::None) => {}
            (0, Command::Twist(t)) => {
                if self.a.fail_at_s > 0.0 && self.time >= self.a.fail_at_s {
                    return Ok(()); // the link is cut: the servo never hears it
                }
                if self.watchdog.fed() {
                    self.twist =
                        Vector6::new(t.linear[0], t.linear[1], t.linear[2], t.angular[0], t.angular[1], t.angular[2]);
                }
            }
            (1, Command::Fingers(f)) => {
                self.hand_command = HandCommand {
                    spread: f.spread,
                    targets: f.angles,
                    speed: f.speed.clamp(0.0, FINGER_SPEED),
                    force_limits: f.forces.map(|f| f.clamp(0.0, FINGER_MAX_FORCE)),
                };
            }
            (0 | 1, other) => {
                let (name, takes) = [(ARM, "twist"), (HAND, "fingers")][actuator];
                return Err(PluginError::new(format!(
                    "pa10.sim: the {name} takes {takes} commands, not {} commands",
                    other.kind()
                )));
            }
            _ => {
                return Err(PluginError::new(format!(
                    "pa10.sim drives actuators 0 (arm) and 1 (hand), not {actuator}"
                )));
            }
        }
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<(), PluginError> {
        let Some(r) = &mut self.running else {
            return Err(PluginError::new("pa10.sim was advanced before it was started"));
        };
        self.time += dt;
        if self.watchdog.advance(dt, &mut self.twist) != WatchdogState::Stopped {
            // Each tick's twist is resolved, through the least squares of
            // its 2 ms servo cycle (`Arm::set_servo_cycle`). Joint velocities
            // held over a cycle instead step the tool's velocity every 2 ms,
            // and the acceleration spikes that makes (the real arm's motors
            // smooth them) made a grasp 1.5× the believed mass slip.
            r.arm.velocity_step(&mut self.q, &self.twist, dt);
        }
        let (grasp, origins) = r.arm.tool_and_origins(&self.q);
        r.tool = grasp;
        // The hand and the world are stepped every few ticks (see
        // `hand_step`), over the time since their last step.
        r.unstepped += dt;
        if r.unstepped + 0.5 * dt >= hand_step(dt) {
            r.step = r.hand.step(&mut r.world, &grasp, r.unstepped, &self.hand_command);
            r.world.step_free(r.unstepped, r.step.held);
            r.unstepped = 0.0;
        }

        // The sensor's acceleration (by differences) and the hand's inertia.
        let p = grasp.translation.vector;
        let v = r.last_position.map_or(Vector3::zeros(), |l| (p - l) / dt);
        r.acceleration = r.last_velocity.map_or(Vector3::zeros(), |l| (v - l) / dt);
        r.last_position = Some(p);
        r.last_velocity = Some(v);

        // What the JR3 feels: the held object's load, contacts of the palm
        // and fingers with the world, the hand's inertia (its weight biased out).
        let g = r.hand.geometry;
        // (Boxes moved by translations: they turn with the grasp frame, no
        // product of rotations.)
        let palm = grasp * Translation3::new(0.0, 0.0, g.palm_height + 0.5 * BARRETT_BASE_TO_PALM);
        let mut boxes = [Obb { pose: palm, half: Vector3::new(0.045, 0.045, 0.5 * BARRETT_BASE_TO_PALM) }; 4];
        let dirs = r.hand.directions();
        for (k, f) in r.hand.fingers.iter().enumerate() {
            let (u, w) = f.tip;
            let d = dirs[k];
            let mid = g.knuckles[k] + d * (0.5 * u);
            boxes[k + 1] = Obb {
                pose: grasp * Translation3::new(mid.x, mid.y, g.palm_height - 0.5 * w),
                half: Vector3::new(0.012, 0.012, 0.5 * w),
            };
        }
        let sensor = Point3::from(p + grasp.rotation * Vector3::new(0.0, 0.0, g.palm_height + BARRETT_BASE_TO_PALM));
        let (mut force, mut torque) =
            r.world.contact_wrench(&boxes, &origins[1..6], r.step.held, CONTACT_STIFFNESS, &sensor);
        force += r.step.load - HAND_MASS * r.acceleration;
        torque += (p - sensor.coords).cross(&r.step.load);
        // Into the sensor's (the tool's) axes.
        let inv = grasp.rotation.inverse();
        let (f, t) = (inv * force, inv * torque);
        r.true_wrench = [f.x, f.y, f.z, t.x, t.y, t.z];
        // The tick's n = 8 raw 8 kHz samples through the selected one-pole
        // low-pass, in closed form: with the input held over the tick the
        // filter moves by (1 − β) of the way, β = (1 − α)ⁿ, and the raw
        // samples' independent noise reaches its output with the standard
        // deviation σ·α·√(Σ β_k²) — one draw per axis instead of n.
        // (Computed once for the tick length: a lockstep run keeps it.)
        if r.jr3_tick.0 != dt {
            let samples = (JR3_RAW_RATE * dt).round().max(1.0);
            let alpha = 1.0 - (-std::f64::consts::TAU * self.a.jr3_filter_hz / JR3_RAW_RATE).exp();
            let keep = (1.0 - alpha).powf(samples);
            let gain = alpha * ((1.0 - keep * keep) / (1.0 - (1.0 - alpha) * (1.0 - alpha))).sqrt();
            r.jr3_tick = (dt, keep, gain);
        }
        let (_, keep, gain) = r.jr3_tick;
        let noisy = r.world.noise;
        for (k, y) in r.filtered.iter_mut().enumerate() {
            let noise = if noisy { r.jr3_noise.noise() * JR3_NOISE[usize::from(k >= 3)] * gain } else { 0.0 };
            *y = r.true_wrench[k] + keep * (*y - r.true_wrench[k]) + noise;
        }
        if self.time + 1e-9 >= r.next[2] {
            render_tips(&mut r.tactile, &r.hand, &r.step, &r.world, &mut r.tactile_noise, noisy);
        }
        Ok(())
    }

    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<(), PluginError> {
        let Some(r) = &mut self.running else {
            return Err(PluginError::new("pa10.sim published before it was started"));
        };
        let due = |next: &mut f64, period: f64| due(next, period, time_s);
        // A braked servo no longer answers: the arm's channels go stale.
        let c = &self.out;
        if !self.watchdog.silent() && due(&mut r.next[0], SERVO_PERIOD) {
            out.write(c.pose, sample(&r.tool), time_s);
            out.write(c.joints, &self.q, time_s);
            out.write(c.flange, sample(&r.arm.flange_in_base(&self.q)), time_s);
        }
        // The JR3 at the control rate, quantised to its counts.
        let mut w = r.filtered;
        for (k, v) in w.iter_mut().enumerate() {
            let lsb = JR3_FULL_SCALE[usize::from(k >= 3)] / JR3_COUNTS;
            // To whole counts (a cast: `round` is a library call, and this runs every tick).
            let counts = (*v / lsb).clamp(-JR3_COUNTS, JR3_COUNTS);
            *v = ((counts + 0.5 * counts.signum()) as i32) as f64 * lsb;
        }
        out.write(c.wrench, &w, time_s);
        let a = r.acceleration;
        out.write(c.acceleration, &[a.x, a.y, a.z], time_s);
        if due(&mut r.next[1], HAND_PERIOD) {
            let f = &r.hand.fingers;
            out.write(c.position, &[f[0].proximal, f[1].proximal, f[2].proximal, r.hand.spread], time_s);
            let noisy = r.world.noise;
            let mut strain = [0.0; 3];
            for (s, finger) in strain.iter_mut().zip(f) {
                let noise = if noisy { r.strain_noise.noise() * STRAIN_NOISE } else { 0.0 };
                let counts = STRAIN_ZERO + finger.force * STRAIN_LEVER * STRAIN_COUNTS_PER_NM + noise;
                *s = ((counts.clamp(0.0, 4095.0) + 0.5) as u32) as f64;
            }
            out.write(c.strain, &strain, time_s);
        }
        if due(&mut r.next[2], TACTILE_PERIOD) {
            for (tip, cells) in c.tips.iter().zip(&r.tactile) {
                out.write(*tip, cells, time_s);
            }
        }
        if due(&mut r.next[3], DISPLAY_PERIOD) {
            // The arm's frames come from the servo's joints: braked, it is silent.
            if !self.watchdog.silent() {
                let mut links = [0.0; LINK_POSE_VALUES];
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

/// Where on the object's surface each fingertip's texture starts (the three
/// fingertips touch different sides), m.
const TIP_SURFACE_OFFSET: [f64; 3] = [0.0, 0.017, 0.031];

/// Renders the fingertip arrays: each touching fingertip's force spread over
/// its contact patch (a line widened by the pad's give on a cylinder, the
/// pad's width on a box face; along the pad, where the object's side
/// overlaps it), modulated by the surface texture under each row.
fn render_tips(
    out: &mut [[f64; TIP_CELLS]; 3],
    hand: &BarrettHand,
    step: &HandStep,
    world: &World,
    noise: &mut CellNoise,
    noisy: bool,
) {
    let a = WEISS_6X13;
    let g = hand.geometry;
    for (k, cells) in out.iter_mut().enumerate() {
        let f = hand.fingers[k];
        let object = step.held.map(|i| &world.objects[i]);
        let patch = object.filter(|_| f.force > 0.0).and_then(|o| {
            let half_across = match o.shape {
                eima_sim_world::Shape::Cylinder => (o.size[0] * f.force / g.stiffness).sqrt().min(0.5 * g.pad[0]),
                eima_sim_world::Shape::Box => 0.5 * g.pad[0],
            };
            // Along the pad (rows run along the fingertip, row 0 at the tip:
            // downwards in G), where the object's side overlaps it.
            let half_height = 0.5 * o.size[2];
            let lo = (step.object_z - half_height).max(f.contact_along - 0.5 * g.pad[1]);
            let hi = (step.object_z + half_height).min(f.contact_along + 0.5 * g.pad[1]);
            (hi > lo).then_some((half_across, lo, hi, o))
        });
        // The load is separable: a row factor (the texture under the row and
        // how much of the row the patch covers along the pad) times a column
        // factor (how much of the column it covers across), so each is
        // computed once per row or column, not per cell.
        let cover =
            |c: f64, l: f64, h: f64| (((c + 0.5 * a.pitch).min(h) - (c - 0.5 * a.pitch).max(l)) / a.pitch).max(0.0);
        let mut rows = [0.0; WEISS_6X13.rows];
        let mut cols = [0.0; WEISS_6X13.cols];
        if let Some((half_across, lo, hi, o)) = patch {
            let area = 2.0 * half_across * (hi - lo);
            // The texture under each row (it varies along the object's height only).
            let mut texture = [1.0; WEISS_6X13.rows];
            let offset = f.contact_along - step.object_z + TIP_SURFACE_OFFSET[k];
            o.texture_rows(offset + a.cell_center(0)[1], a.pitch, &mut texture);
            for (row, r) in rows.iter_mut().enumerate() {
                // Row 0 at the fingertip: the lowest point of the pad.
                let z = f.contact_along + a.cell_center(row * a.cols)[1];
                let fz = cover(z, lo, hi);
                if fz > 0.0 {
                    *r = a.counts(f.force / area * texture[row]) * fz;
                }
            }
            for (col, c) in cols.iter_mut().enumerate() {
                *c = cover(a.cell_center(col)[0], -half_across, half_across);
            }
        }
        for (row_cells, r) in cells.chunks_exact_mut(WEISS_6X13.cols).zip(rows) {
            if r == 0.0 {
                noise.unloaded(row_cells, noisy); // (most rows: off the contact)
                continue;
            }
            for (cell, c) in row_cells.iter_mut().zip(cols) {
                *cell = noise.cell(r * c, noisy);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hand_is_stepped_in_whole_ticks_within_its_own_cycle() {
        for (dt, ticks) in [(1e-3, 4.0), (0.5e-3, 8.0), (2e-3, 2.0), (4e-3, 1.0), (10e-3, 1.0)] {
            assert_eq!(hand_step(dt), ticks * dt, "at {dt} s ticks");
        }
    }

    /// Closing, the fingers move every 4th tick of 1 ms and on no other,
    /// 4 ms of motion at a time.
    #[test]
    fn the_fingers_move_every_fourth_tick() {
        use eima_plugin_api::{FingersCommand, Twist};
        use eima_sim_world::WorldSpec;
        let mut s =
            Pa10Sim::build(Pa10SimAttributes::defaults().unwrap(), &Outputs::new(Pa10Sim::ID, Pa10Sim::PROVIDES))
                .unwrap();
        s.start(&DriverSetup {
            control_dt_s: 1e-3,
            base_pose: Pose::IDENTITY,
            home_joints: vec![0.0, -0.16, 0.0, 1.19, 0.0, -2.6, 0.0].into(),
            world: WorldSpec { seed: 1, noise: false, objects: Vec::new().into(), obstacles: Vec::new().into() },
        })
        .unwrap();
        let close = FingersCommand { spread: 0.0, angles: [1.0; 3], speed: 1.0, forces: [5.0; 3] };
        s.command(1, &close.into()).unwrap();
        let proximal = |s: &Pa10Sim| s.running.as_ref().unwrap().hand.fingers[0].proximal;
        let mut moves = Vec::new();
        for k in 1..=40 {
            let before = proximal(&s);
            s.command(0, &Twist::ZERO.into()).unwrap();
            s.advance(1e-3).unwrap();
            if proximal(&s) != before {
                moves.push((k, proximal(&s) - before));
            }
        }
        assert_eq!(moves.iter().map(|m| m.0).collect::<Vec<_>>(), (4..=40).step_by(4).collect::<Vec<_>>());
        assert!(moves.iter().all(|m| (m.1 - 4e-3).abs() < 1e-12), "4 ms at 1 rad/s each: {moves:?}");
    }
}
