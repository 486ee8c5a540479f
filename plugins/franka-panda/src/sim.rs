//! `panda.sim`: the platform's simulation backend: the Panda arm, its
//! joint-torque-based external wrench estimate and the Franka Hand, in the
//! shared world (`eima-sim-world`). One driver, as on the other platforms:
//! the devices share one physical world and one lockstep clock; each keeps
//! the channels, rate, resolution and noise libfranka gives it.
//!
//! - **Arm**: the kinematic chain of the URDF the `urdf` attribute names
//!   (empty: the one this bundle ships, `urdf/panda.urdf`, compiled in),
//!   from `base_link` through `flange_link` to `tool_link`; joint position
//!   and speed limits (the `joint_*` attributes) and joint accelerations
//!   within `joint_max_acceleration` (the whole joint step is scaled back
//!   towards the last one when a joint would exceed its own). 1 kHz
//!   Cartesian velocity interface (libfranka's CartesianVelocities): the
//!   world-frame tool twist (the base frame's, turned by the base pose) is
//!   clamped by the rate limiter to 1.7 m/s, 2.5 rad/s and changes of at
//!   most 13 m/s², 25 rad/s² a tick (the jerk limits are not modelled);
//!   null-space motion keeps the redundant arm away from its joint limits,
//!   as on the PA-10 (q4 and q6 have one-sided ranges). The
//!   communication-loss reflex is the driver contract's command watchdog:
//!   after `watchdog_cycles` lost 1 ms packets (20, assumed) the arm stops
//!   at `brake_deceleration` and goes silent (`hardware_failure`); the stop
//!   is the robot's own, not held to the rate limiter or the joints'
//!   acceleration limits, so it ends within v·N·T + v²/2a. Every arm
//!   command, `Command::None` too, is a packet.
//!   Publishes `arm.pose`, `arm.joints`, `arm.flange_pose` at 1 kHz.
//! - **External wrench**: what the hand and its load exert on the robot
//!   (the held object's load, contacts of the hand, fingers and joints with
//!   the world), as libfranka's `O_F_ext_hat_K` at the tool centre point in
//!   base axes (`franka.o_f_ext_hat_k`) and as joint torques Jᵀ·F
//!   (`franka.tau_ext_hat_filtered`), at 1 kHz, with noise (σ 0.5 N) and a
//!   bias drifting slowly by up to 2 N (assumed); per-axis
//!   `franka.cartesian_contact` and `franka.cartesian_collision` flags
//!   against the `contact_*` and `collision_*` thresholds (setCollisionBehavior).
//! - **Franka Hand**: `Command::Gripper` with `force` 0 is libfranka's
//!   `move(width, speed)`; with a force it is `grasp(width, speed, force,
//!   ε_inner, ε_outer)`: the fingers close at `speed` until the object stops
//!   them and push with `force` (≤ 70 N); it is grasped while the opening
//!   lies in [width − ε_inner, width + ε_outer]. The fingertips are
//!   compliant in shear (`FINGER_SHEAR_STIFFNESS`, 5 kN/m each, assumed):
//!   a lift loads them gradually, so an object too heavy for the grip
//!   shows the static peak 2μ_sF in the wrench before it slips at 2μ_kF.
//!   A command cannot carry the
//!   ε window (`GripperCommand` has no place for it): it is the driver's
//!   `epsilon_inner` / `epsilon_outer` attributes (default libfranka's 5 mm).
//!   Publishes `franka_hand.width` and `franka_hand.is_grasped` at ≈ 30 Hz.
//!
//! And for display only: `arm.link_poses` (the base, the URDF's link frames
//! 1–6, the flange, the tool) and `sim.object_poses`.
//! Attribute `fail_at_s` (> 0): from then the arm's packets are lost (a cut
//! cable), so its reflex stops it.

use std::path::Path;

use eima_plugin_api::{
    ARM, Attributes, Channel, ChannelWriter, Command, Component, DriverSetup, HAND, HardwareDriver, Output, Outputs,
    PluginError, Pose, Provided,
    channels::{
        ARM_FLANGE_POSE, ARM_JOINTS, ARM_LINK_POSES, ARM_POSE, OBJECT_POSE_VALUES, SIM_OBJECT_POSES, link_pose_values,
    },
};
use eima_sim_world::{
    Arm, CommandWatchdog, DISPLAY_PERIOD, Obb, PadGeometry, ParallelGrip, Rng, UrdfChain, WatchdogState, World, due,
    link_poses, object_poses, place_arm, pose_array,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::spec::*;

const JOINTS: Channel<[f64; 7]> = ARM_JOINTS.with_len::<7>();
const LINKS_SHOWN: Channel<[f64; link_pose_values(7)]> = ARM_LINK_POSES.with_len::<{ link_pose_values(7) }>();

/// `panda.sim`'s attributes.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct PandaSimAttributes {
    /// `sim`: this simulation (the only backend of this build).
    #[attr(choices = ["sim"], default = "sim")]
    pub backend: String,
    /// The arm's URDF (a relative path is the manifest's folder's), or empty
    /// for the one this bundle ships (urdf/panda.urdf, compiled in).
    #[attr(file, default = "")]
    pub urdf: String,
    /// The URDF's base link.
    #[attr(default = "panda_link0")]
    pub base_link: String,
    /// The URDF's flange link.
    #[attr(default = "panda_link8")]
    pub flange_link: String,
    /// The URDF's tool link (the fingertips' centre point).
    #[attr(default = "panda_fingertip_tcp")]
    pub tool_link: String,
    /// Lower joint limits (FCI docs).
    #[attr(unit = "rad", range = (-7, 7), default = JOINT_MIN)]
    pub joint_min: [f64; 7],
    /// Upper joint limits (FCI docs).
    #[attr(unit = "rad", range = (-7, 7), default = JOINT_MAX)]
    pub joint_max: [f64; 7],
    /// Joint speed limits (FCI docs).
    #[attr(unit = "rad/s", range = (0, 20), default = JOINT_MAX_SPEED)]
    pub joint_max_speed: [f64; 7],
    /// Joint acceleration limits (FCI docs).
    #[attr(unit = "rad/s²", range = (0.1, 100), default = JOINT_MAX_ACCELERATION)]
    pub joint_max_acceleration: [f64; 7],
    /// Communication-loss reflex: lost 1 ms packets after which the arm stops (assumed: 20).
    #[attr(range = (1, 1000), default = REFLEX_PACKETS)]
    pub watchdog_cycles: u32,
    /// How fast the reflex stops the tool (assumed).
    #[attr(unit = "m/s²", range = (0.1, 100), default = REFLEX_DECELERATION[0])]
    pub brake_deceleration: f64,
    /// A grasp succeeds down to this much below its width.
    #[attr(unit = "m", range = (0, 0.08), default = DEFAULT_EPSILON)]
    pub epsilon_inner: f64,
    /// A grasp succeeds up to this much above its width.
    #[attr(unit = "m", range = (0, 0.08), default = DEFAULT_EPSILON)]
    pub epsilon_outer: f64,
    /// Contact threshold of each force axis (setCollisionBehavior).
    #[attr(unit = "N", range = (0.1, 200), default = CONTACT_THRESHOLD[0])]
    pub contact_force: f64,
    /// Contact threshold of each torque axis.
    #[attr(unit = "N·m", range = (0.01, 100), default = CONTACT_THRESHOLD[1])]
    pub contact_torque: f64,
    /// Collision threshold of each force axis.
    #[attr(unit = "N", range = (0.1, 200), default = COLLISION_THRESHOLD[0])]
    pub collision_force: f64,
    /// Collision threshold of each torque axis.
    #[attr(unit = "N·m", range = (0.01, 100), default = COLLISION_THRESHOLD[1])]
    pub collision_torque: f64,
    /// Simulated link failure: the arm's packets are lost from this time (0: never).
    #[attr(unit = "s", range = (0, 1e6), default = 0.0)]
    pub fail_at_s: f64,
}

/// The handles of the channels it publishes.
struct Published {
    pose: Output<Pose>,
    joints: Output<[f64; 7]>,
    flange: Output<Pose>,
    wrench: Output<[f64; 6]>,
    torques: Output<[f64; 7]>,
    contact: Output<[f64; 6]>,
    collision: Output<[f64; 6]>,
    width: Output<f64>,
    grasped: Output<f64>,
    links: Output<[f64; link_pose_values(7)]>,
    objects: Output<[f64; OBJECT_POSE_VALUES]>,
}

/// The hand's last command, as libfranka's calls.
#[derive(Debug, Clone, Copy, PartialEq)]
enum HandCall {
    Move { width: f64, speed: f64 },
    Grasp { width: f64, speed: f64, force: f64 },
}

/// The simulated Panda, its wrench estimate and the Franka Hand (see the module docs).
pub struct PandaSim {
    a: PandaSimAttributes,
    chain: UrdfChain,
    /// The tool centre point's distance beyond the flange, m (from the URDF).
    tcp_offset: f64,
    q: [f64; 7],
    dq: [f64; 7],
    twist: Vector6<f64>,
    applied: Vector6<f64>,
    hand: HandCall,
    time: f64,
    watchdog: CommandWatchdog,
    out: Published,
    running: Option<Running>,
}

struct Running {
    arm: Arm<7>,
    world: World,
    grip: ParallelGrip,
    grasped: bool,
    wrench: [f64; 6],
    torques: [f64; 7],
    noise: Rng,
    /// Each axis's drift: amplitude, angular frequency, phase.
    drift: [[f64; 3]; 6],
    next: [f64; 3],
}

/// The grasp frame on the URDF's tool link: the tool link turned half a
/// turn about its x (approach along the grasp frame's −z, fingers along its
/// y), so that with the hand pointing down it is the world's.
fn grasp_on_tool() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Reads the URDF chain the attributes name.
pub fn read_chain(a: &PandaSimAttributes) -> Result<UrdfChain, String> {
    let (text, name) = if a.urdf.is_empty() {
        (SHIPPED_URDF.to_owned(), SHIPPED_URDF_NAME.to_owned())
    } else {
        // The runtime has made a relative path the manifest folder's.
        let p = Path::new(&a.urdf);
        let text = std::fs::read_to_string(p).map_err(|e| format!("panda.sim: cannot read urdf `{}`: {e}", a.urdf))?;
        (text, a.urdf.clone())
    };
    UrdfChain::parse(&text, &name, &a.base_link, &a.flange_link, &a.tool_link)
}

/// A pose as a pose channel's sample.
fn pose(p: &Isometry3<f64>) -> Pose {
    let [x, y, z, qx, qy, qz, qw] = pose_array(p);
    Pose { position: [x, y, z], orientation: [qx, qy, qz, qw] }
}

fn wrong_kind(actuator: &str, takes: &str, command: &Command) -> PluginError {
    PluginError::new(format!("panda.sim: the {actuator} takes {takes} commands, not {}", command.kind()))
}

/// `v` moved towards `target` by at most `step` (as a vector's norm).
fn towards(v: &mut Vector3<f64>, target: Vector3<f64>, step: f64) {
    let d = target - *v;
    let n = d.norm();
    *v = if n <= step { target } else { *v + d * (step / n) };
}

impl Component for PandaSim {
    const ID: &'static str = "panda.sim";
    const DOC: &'static str = "Simulated Franka Emika Panda (URDF kinematics), its external wrench estimate and the Franka Hand in the shared world.";
    type Attributes = PandaSimAttributes;
}

impl HardwareDriver for PandaSim {
    const ACTUATORS: &'static [&'static str] = &[ARM, HAND];
    const PROVIDES: &'static [Provided] = &[
        ARM_POSE.every(CONTROL_PERIOD),
        JOINTS.every(CONTROL_PERIOD),
        ARM_FLANGE_POSE.every(CONTROL_PERIOD),
        EXTERNAL_WRENCH.every(CONTROL_PERIOD),
        EXTERNAL_TORQUES.every(CONTROL_PERIOD),
        CARTESIAN_CONTACT.every(CONTROL_PERIOD),
        CARTESIAN_COLLISION.every(CONTROL_PERIOD),
        HAND_WIDTH.every(HAND_PERIOD),
        HAND_IS_GRASPED.every(HAND_PERIOD),
        // For display only (recordings draw the scene from them).
        LINKS_SHOWN.every(DISPLAY_PERIOD),
        SIM_OBJECT_POSES.every(DISPLAY_PERIOD),
    ];

    fn build(a: PandaSimAttributes, outputs: &Outputs) -> Result<Self, PluginError> {
        if (0..7).any(|i| a.joint_min[i] >= a.joint_max[i]) {
            return Err(PluginError::new("every joint_min must be below its joint_max"));
        }
        let chain = read_chain(&a).map_err(PluginError::new)?;
        if chain.joints.len() != 7 {
            return Err(PluginError::new(format!(
                "panda.sim: the URDF's chain from `{}` to `{}` has {} revolute joints; the Panda has 7",
                a.base_link,
                a.tool_link,
                chain.joints.len()
            )));
        }
        let watchdog = CommandWatchdog::new(
            CONTROL_PERIOD,
            f64::from(a.watchdog_cycles),
            a.brake_deceleration,
            REFLEX_DECELERATION[1],
        );
        Ok(Self {
            tcp_offset: chain.tool.translation.vector.norm(),
            chain,
            q: [0.0; 7],
            dq: [0.0; 7],
            twist: Vector6::zeros(),
            applied: Vector6::zeros(),
            hand: HandCall::Move { width: HAND_MAX_WIDTH, speed: HAND_MAX_SPEED },
            time: 0.0,
            watchdog,
            out: Published {
                pose: outputs.get(ARM_POSE)?,
                joints: outputs.get(JOINTS)?,
                flange: outputs.get(ARM_FLANGE_POSE)?,
                wrench: outputs.get(EXTERNAL_WRENCH)?,
                torques: outputs.get(EXTERNAL_TORQUES)?,
                contact: outputs.get(CARTESIAN_CONTACT)?,
                collision: outputs.get(CARTESIAN_COLLISION)?,
                width: outputs.get(HAND_WIDTH)?,
                grasped: outputs.get(HAND_IS_GRASPED)?,
                links: outputs.get(LINKS_SHOWN)?,
                objects: outputs.get(SIM_OBJECT_POSES)?,
            },
            running: None,
            a,
        })
    }

    fn start(&mut self, setup: &DriverSetup) -> Result<(), PluginError> {
        let b = setup.base_pose;
        let limits = [self.a.joint_min, self.a.joint_max, self.a.joint_max_speed];
        let tool = self.chain.tool * grasp_on_tool();
        let chain = &self.chain;
        let (arm, q) = place_arm(
            |base, tool| chain.arm::<7>(base, tool).expect("seven joints, checked at build"),
            "Panda",
            b.position,
            b.orientation,
            tool,
            &limits,
            &setup.home_joints,
        )
        .map_err(PluginError::new)?;
        self.q = q;
        let mut world = World::from_spec(&setup.world).map_err(PluginError::new)?;
        let pad = PadGeometry {
            width: FINGER_PAD[0],
            height: FINGER_PAD[1],
            stiffness: FINGER_PAD[2],
            shear_stiffness: Some(FINGER_SHEAR_STIFFNESS),
        };
        let mut drift_rng = world.noise_source();
        let drift = std::array::from_fn(|k| {
            let amplitude = WRENCH_DRIFT[usize::from(k >= 3)] * (0.5 + 0.5 * drift_rng.uniform());
            let period = DRIFT_PERIOD_S[0] + (DRIFT_PERIOD_S[1] - DRIFT_PERIOD_S[0]) * drift_rng.uniform();
            [amplitude, std::f64::consts::TAU / period, std::f64::consts::TAU * drift_rng.uniform()]
        });
        self.running = Some(Running {
            arm,
            grip: ParallelGrip::new(pad, HAND_MAX_WIDTH, HAND_ACCELERATION),
            grasped: false,
            wrench: [0.0; 6],
            torques: [0.0; 7],
            noise: world.noise_source(),
            drift,
            next: [0.0; 3],
            world,
        });
        Ok(())
    }

    fn command(&mut self, actuator: usize, command: &Command) -> Result<(), PluginError> {
        if !command.is_finite() {
            return Err(PluginError::new(format!("panda.sim: a non-finite command for actuator {actuator}")));
        }
        let lost = self.a.fail_at_s > 0.0 && self.time >= self.a.fail_at_s;
        match (actuator, command) {
            (0, Command::Twist(t)) => {
                if !lost && self.watchdog.fed() {
                    self.twist =
                        Vector6::new(t.linear[0], t.linear[1], t.linear[2], t.angular[0], t.angular[1], t.angular[2]);
                }
            }
            (0, Command::None) => {
                if !lost {
                    self.watchdog.fed();
                }
            }
            (0, other) => return Err(wrong_kind(ARM, "twist", other)),
            (1, Command::Gripper(g)) => {
                let (width, speed) = (g.width.clamp(0.0, HAND_MAX_WIDTH), g.speed.clamp(0.0, HAND_MAX_SPEED));
                let call = if g.force > 0.0 {
                    HandCall::Grasp { width, speed, force: g.force.min(HAND_MAX_FORCE) }
                } else {
                    HandCall::Move { width, speed }
                };
                if call != self.hand {
                    // A new call: its success is judged afresh.
                    if let Some(r) = &mut self.running {
                        r.grasped = false;
                    }
                    self.hand = call;
                }
            }
            (1, Command::None) => {}
            (1, other) => return Err(wrong_kind(HAND, "gripper", other)),
            _ => {
                return Err(PluginError::new(format!(
                    "panda.sim drives actuators 0 (arm) and 1 (hand), not {actuator}"
                )));
            }
        }
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<(), PluginError> {
        let Some(r) = &mut self.running else {
            return Err(PluginError::new("panda.sim was advanced before it was started"));
        };
        self.time += dt;
        // The reflex brakes the motion the arm has (the watchdog leaves it
        // alone until it trips).
        let state = self.watchdog.advance(dt, &mut self.applied);
        if state != WatchdogState::Stopped {
            // The reflex is the robot's own stop at `brake_deceleration`,
            // outside the limits libfranka holds commands to: scaled to the
            // joints' acceleration limits, a stop from 0.1 m/s upwards at the
            // ready pose took 2.69 mm where v·N·T + v²/2a allows 2.50.
            let braking = state == WatchdogState::Braking;
            if !braking {
                // The rate limiter: speeds, then their change a tick.
                let (mut v, mut w) =
                    (self.applied.fixed_rows::<3>(0).into_owned(), self.applied.fixed_rows::<3>(3).into_owned());
                let clamp = |x: Vector3<f64>, max: f64| if x.norm() > max { x * (max / x.norm()) } else { x };
                let [[v_max, a_max], [w_max, alpha_max]] = CARTESIAN_LIMITS;
                towards(&mut v, clamp(self.twist.fixed_rows::<3>(0).into_owned(), v_max), a_max * dt);
                towards(&mut w, clamp(self.twist.fixed_rows::<3>(3).into_owned(), w_max), alpha_max * dt);
                self.applied = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
            }
            let before = self.q;
            let mut q = self.q;
            r.arm.velocity_step(&mut q, &self.applied, dt);
            // Joint accelerations (not while braking): the step scaled back
            // towards the last one.
            let mut scale: f64 = 1.0;
            for i in 0..7 {
                let change = (q[i] - before[i]) / dt - self.dq[i];
                let allowed = self.a.joint_max_acceleration[i] * dt;
                if !braking && change.abs() > allowed {
                    scale = scale.min(allowed / change.abs());
                }
            }
            let joints = r.arm.joints();
            for i in 0..7 {
                let next = if braking {
                    q[i]
                } else {
                    before[i] + (self.dq[i] + scale * ((q[i] - before[i]) / dt - self.dq[i])) * dt
                };
                self.q[i] = next.clamp(joints[i].min, joints[i].max);
                self.dq[i] = (self.q[i] - before[i]) / dt;
            }
        } else {
            self.dq = [0.0; 7];
        }
        let (grasp, origins) = r.arm.tool_and_origins(&self.q);
        let (target, speed, force) = match self.hand {
            HandCall::Move { width, speed } => (width, speed, 0.0),
            HandCall::Grasp { speed, force, .. } => (0.0, speed, force),
        };
        let (step, held) = r.grip.step(&mut r.world, &grasp, dt, target, speed, force);
        r.world.step_free(dt, held);
        if let HandCall::Grasp { width, .. } = self.hand {
            let w = step.opening;
            let inside = w >= width - self.a.epsilon_inner && w <= width + self.a.epsilon_outer;
            // Grasped once the fingers stop on something within the window;
            // no longer once the opening leaves it.
            r.grasped = inside && (r.grasped || step.contact.is_some());
        } else {
            r.grasped = false;
        }

        // What the joint torque sensors attribute to the outside: contacts of
        // the hand's housing and fingers and of the arm's joints with the
        // world, and the held object's load; about the tool centre point.
        let opening = step.opening;
        // (Moved by a translation: the boxes turn with the grasp frame, no
        // product of rotations.)
        let in_grasp =
            |x: f64, y: f64, z: f64, half: Vector3<f64>| Obb { pose: grasp * Translation3::new(x, y, z), half };
        // (In the grasp frame, +z points back to the flange.)
        let reach = self.tcp_offset;
        let housing_z = reach - 0.5 * HOUSING_SIZE[2];
        let finger_length = reach - FINGER_BASE + 0.5 * FINGER_PAD[1];
        let finger_half = Vector3::new(0.5 * FINGER_PAD[0], 0.5 * FINGER_THICKNESS, 0.5 * finger_length);
        let finger_z = 0.5 * finger_length - 0.5 * FINGER_PAD[1];
        let finger_y = 0.5 * opening + 0.5 * FINGER_THICKNESS;
        let boxes = [
            in_grasp(0.0, 0.0, housing_z, Vector3::from(HOUSING_SIZE) * 0.5),
            in_grasp(0.0, finger_y, finger_z, finger_half),
            in_grasp(0.0, -finger_y, finger_z, finger_half),
        ];
        let tcp = Point3::from(grasp.translation.vector);
        let (mut force, torque) = r.world.contact_wrench(&boxes, &origins[1..6], held, CONTACT_STIFFNESS, &tcp);
        force += step.load;
        let jac = r.arm.jacobian(&self.q);
        let wrench = Vector6::new(force.x, force.y, force.z, torque.x, torque.y, torque.z);
        let tau = jac.tr_mul(&wrench);
        // Into the base's axes.
        let inv = r.arm.base().rotation.inverse();
        let (f, t) = (inv * force, inv * torque);
        r.wrench = [f.x, f.y, f.z, t.x, t.y, t.z];
        for (o, v) in r.torques.iter_mut().zip(tau.iter()) {
            *o = *v;
        }
        Ok(())
    }

    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<(), PluginError> {
        let Some(r) = &mut self.running else {
            return Err(PluginError::new("panda.sim published before it was started"));
        };
        let c = &self.out;
        let arm = !self.watchdog.silent();
        let noisy = r.world.noise;
        if arm {
            let grasp = r.arm.tool_in_world(&self.q);
            out.write(c.pose, pose(&grasp), time_s);
            out.write(c.joints, &self.q, time_s);
            out.write(c.flange, pose(&r.arm.flange_in_base(&self.q)), time_s);
            let mut w = r.wrench;
            let mut contact = [0.0; 6];
            let mut collision = [0.0; 6];
            for (k, v) in w.iter_mut().enumerate() {
                let torque = usize::from(k >= 3);
                if noisy {
                    let [amplitude, omega, phase] = r.drift[k];
                    *v += amplitude * (omega * time_s + phase).sin() + r.noise.noise() * WRENCH_NOISE[torque];
                }
                let [lo, hi] = if torque == 0 {
                    [self.a.contact_force, self.a.collision_force]
                } else {
                    [self.a.contact_torque, self.a.collision_torque]
                };
                contact[k] = f64::from(u8::from(v.abs() > lo));
                collision[k] = f64::from(u8::from(v.abs() > hi));
            }
            let mut tau = r.torques;
            if noisy {
                for t in &mut tau {
                    *t += r.noise.noise() * WRENCH_NOISE[1];
                }
            }
            out.write(c.wrench, &w, time_s);
            out.write(c.torques, &tau, time_s);
            out.write(c.contact, &contact, time_s);
            out.write(c.collision, &collision, time_s);
        }
        if due(&mut r.next[0], HAND_PERIOD, time_s) {
            out.write(c.width, r.grip.opening(), time_s);
            out.write(c.grasped, f64::from(u8::from(r.grasped)), time_s);
        }
        if due(&mut r.next[1], DISPLAY_PERIOD, time_s) {
            if arm {
                let mut links = [0.0; link_pose_values(7)];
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
        self.applied = Vector6::zeros();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use eima_plugin_api::Twist;
    use eima_sim_world::WorldSpec;

    use super::*;

    /// A started `panda.sim` at the manifest's home pose, nothing in its world.
    fn started(a: PandaSimAttributes) -> PandaSim {
        let mut s = PandaSim::build(a, &Outputs::new(PandaSim::ID, PandaSim::PROVIDES)).unwrap();
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
        // The usual ready pose (PLATFORMS.md), the manifest's home.
        let home = [0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4];
        s.start(&DriverSetup {
            control_dt_s: CONTROL_PERIOD,
            base_pose: Pose::IDENTITY,
            home_joints: home.to_vec().into(),
            world: WorldSpec { seed: 1, noise: false, objects: Vec::new().into(), obstacles: Vec::new().into() },
        })
        .unwrap();
        s
    }

    fn tool(s: &PandaSim) -> Vector3<f64> {
        let r = s.running.as_ref().unwrap();
        r.arm.tool_and_origins(&s.q).0.translation.vector
    }

    /// The communication-loss reflex stops the tool within the watchdog's
    /// stopping distance, v·N·T + v²/2a, from where it was at the last
    /// command: the rate limiter and the joints' acceleration limits must
    /// not stretch the braking.
    #[test]
    fn the_reflex_stops_the_tool_within_its_stopping_distance() {
        for (direction, v) in [([0.0, 0.0, 1.0], 0.1), ([1.0, 0.0, 0.0], 0.25), ([0.0, 0.6, -0.8], 0.2)] {
            let mut s = started(PandaSimAttributes::defaults().unwrap());
            let twist = Twist::linear(direction.map(|d| d * v));
            for _ in 0..400 {
                s.command(0, &twist.into()).unwrap();
                s.advance(CONTROL_PERIOD).unwrap();
            }
            let from = tool(&s);
            for _ in 0..2000 {
                s.advance(CONTROL_PERIOD).unwrap();
            }
            let moved = (tool(&s) - from).norm();
            let bound = s.watchdog.stopping_distance(v);
            assert!(s.watchdog.silent(), "stopped");
            println!("{direction:?} at {v} m/s: moved {:.3} mm, bound {:.3} mm", moved * 1e3, bound * 1e3);
            assert!(
                moved <= bound,
                "{direction:?} at {v} m/s: moved {:.3} mm, bound {:.3} mm",
                moved * 1e3,
                bound * 1e3
            );
        }
    }
}
