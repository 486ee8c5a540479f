//! Cartesian arm controllers over the common velocity interface.

use eima_plugin_api::{
    ARM, Attributes, ChannelId, Command, Component, Input, Inputs, PluginError, Pose, PrimitiveController, SensorFrame,
    StepStatus, TickContext, Twist, channels::ARM_POSE,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The attributes of [`CartesianMoveToPose`]. Every one may change while
/// the controller runs.
#[derive(Attributes, Debug, Clone)]
pub struct MoveToPoseAttributes {
    /// Waypoint positions of the tool centre point, world frame, x y z each; empty: hold.
    #[attr(unit = "m", tuple = 3, range = (-100, 100), default = [])]
    pub positions: Vec<f64>,
    /// Waypoint orientations (x y z w each, world frame), one per position, or empty to keep the current one;
    /// [0, 0, 0, 0] for a waypoint keeps the orientation the tool has when it starts towards it (the last one
    /// given, or the state's entry orientation).
    #[attr(tuple = 4, range = (-1, 1), default = [])]
    pub orientations: Vec<f64>,
    /// Speed limit of the tool centre point.
    #[attr(unit = "m/s", range = (1e-4, 5.5), default = 0.10)]
    pub max_linear_speed: f64,
    /// Angular speed limit of the tool.
    #[attr(unit = "rad/s", range = (1e-4, 2.0 * std::f64::consts::PI), default = 0.5)]
    pub max_angular_speed: f64,
    /// Proportional gain of the approach to the last waypoint.
    #[attr(unit = "1/s", range = (0.01, 1000.0), default = 4.0)]
    pub gain: f64,
    /// How close to a waypoint counts as reached.
    #[attr(unit = "m", range = (1e-6, 0.1), default = 1e-3)]
    pub position_tolerance: f64,
    /// How close to a waypoint's orientation counts as reached.
    #[attr(unit = "rad", range = (1e-6, 1.0), default = 0.01)]
    pub orientation_tolerance: f64,
    /// How fast the commanded linear velocity may change.
    #[attr(unit = "m/s²", range = (1e-3, 100.0), default = 0.5)]
    pub max_linear_acceleration: f64,
    /// How fast the commanded angular velocity may change.
    #[attr(unit = "rad/s²", range = (1e-3, 100.0), default = 2.0)]
    pub max_angular_acceleration: f64,
}

/// Moves the arm's tool centre point through a list of waypoints in straight
/// lines, at most `max_linear_speed` / `max_angular_speed`, slowing with a
/// proportional law (`gain`) into the last one. Position and orientation
/// move together: each waypoint's orientation is reached as its position is,
/// the slower of the two setting the pace. The commanded velocity
/// changes by at most `max_linear_acceleration` / `max_angular_acceleration`
/// (from rest on entry), so it never jumps. Done when the last waypoint is
/// reached within the tolerances. A waypoint without orientation (no
/// `orientations` at all, or `[0, 0, 0, 0]` for it) keeps the orientation the
/// tool has when it starts towards it: the last orientation given before it,
/// or the one the tool had when the state was entered.
///
/// Every attribute may change while running (the waypoints are re-read;
/// the run state is kept); a change that leaves `orientations` neither empty
/// nor one per position is refused and undone.
///
/// Reads `arm.pose` (`x y z qx qy qz qw`, world frame); writes a world-frame twist.
#[derive(Debug, Clone)]
pub struct CartesianMoveToPose {
    attributes: MoveToPoseAttributes,
    pose: Input<Pose>,
    /// The waypoints of `attributes.positions`.
    positions: Vec<Vector3<f64>>,
    /// Of `attributes.orientations`: one per position (`None`: keep the
    /// orientation), or empty (keep it throughout).
    orientations: Vec<Option<UnitQuaternion<f64>>>,
    // Run state, reset by `enter`.
    next: usize,
    held_orientation: Option<UnitQuaternion<f64>>,
    last_linear: Vector3<f64>,
    last_angular: Vector3<f64>,
}

fn quaternion(q: [f64; 4]) -> Result<UnitQuaternion<f64>, PluginError> {
    let [x, y, z, w] = q;
    let raw = Quaternion::new(w, x, y, z);
    let n = raw.norm();
    if !n.is_finite() || n < 1e-9 {
        return Err(PluginError::new(format!("orientation [{x}, {y}, {z}, {w}] is not a rotation (norm {n})")));
    }
    Ok(UnitQuaternion::from_quaternion(raw))
}

impl Component for CartesianMoveToPose {
    const ID: &'static str = "common.cartesian_move_to_pose";
    const DOC: &'static str = "Straight-line Cartesian moves through waypoints on the common arm velocity interface.";
    type Attributes = MoveToPoseAttributes;
}

impl CartesianMoveToPose {
    /// The orientation to reach at waypoint `i`: its own, else the last one
    /// given before it, else the one the state was entered with.
    fn target_orientation(&self, i: usize) -> Option<UnitQuaternion<f64>> {
        self.orientations.get(..=i).and_then(|given| given.iter().rev().find_map(|q| *q)).or(self.held_orientation)
    }
}

impl PrimitiveController for CartesianMoveToPose {
    const ACTUATOR: &'static str = ARM;
    const READS: &'static [ChannelId] = &[ARM_POSE.id()];

    fn build(attributes: MoveToPoseAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        let mut c = Self {
            attributes,
            pose: inputs.get(ARM_POSE)?,
            positions: Vec::new(),
            orientations: Vec::new(),
            next: 0,
            held_orientation: None,
            last_linear: Vector3::zeros(),
            last_angular: Vector3::zeros(),
        };
        c.attributes_changed()?;
        Ok(c)
    }

    fn enter(&mut self, _ctx: &TickContext) -> Result<(), PluginError> {
        self.next = 0;
        self.held_orientation = None;
        self.last_linear = Vector3::zeros();
        self.last_angular = Vector3::zeros();
        Ok(())
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> Result<StepStatus, PluginError> {
        let Some(pose) = frame.get(&self.pose) else {
            return Err(PluginError::new("the `arm.pose` channel has no sample"));
        };
        if !pose.to_array().iter().all(|v| v.is_finite()) {
            return Err(PluginError::new("the `arm.pose` channel holds a non-finite pose"));
        }
        let a = &self.attributes;
        let position = Vector3::from(pose.position);
        let orientation = quaternion(pose.orientation)?;
        let held = *self.held_orientation.get_or_insert(orientation);

        if self.positions.is_empty() {
            *out = Command::Twist(Twist::ZERO);
            return Ok(StepStatus::Done);
        }
        // Pass intermediate waypoints once within reach of this tick's motion.
        let pass_radius = a.position_tolerance.max(a.max_linear_speed * ctx.dt_s);
        while self.next + 1 < self.positions.len() {
            let reached_position = (self.positions[self.next] - position).norm() <= pass_radius;
            let reached_orientation = self.target_orientation(self.next).is_none_or(|q| {
                q.angle_to(&orientation) <= a.orientation_tolerance.max(a.max_angular_speed * ctx.dt_s)
            });
            if reached_position && reached_orientation {
                self.next += 1;
            } else {
                break;
            }
        }
        let last = self.next + 1 == self.positions.len();
        let target = self.positions[self.next];
        let target_q = self.target_orientation(self.next).unwrap_or(held);

        let error = target - position;
        let distance = error.norm();
        // Rotation that takes the current orientation to the target, in the world frame.
        let rotation = target_q * orientation.inverse();
        let (axis, angle) =
            rotation.axis_angle().map_or((Vector3::zeros(), 0.0), |(axis, angle)| (axis.into_inner(), angle));
        // One straight line in position and orientation: both cover the same
        // fraction of what is left each tick, so they arrive together, at the
        // pace of the slower at its speed limit (into the last waypoint no
        // faster than the proportional law). Paced apart, the turn arrived
        // long before the position at full angular speed, overshot by ω²/2α
        // (a waypoint on the way gets no slowing) and swung around its
        // target undamped while the position swung around its own: a
        // waypoint needing both at one tick could be missed for ever.
        let settle = if last { 1.0 / a.gain } else { 0.0 };
        let time_to_go = (distance / a.max_linear_speed).max(angle / a.max_angular_speed).max(settle);
        let (linear, angular) = if time_to_go > 0.0 {
            (error / time_to_go, axis * (angle / time_to_go))
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };

        if last && distance <= a.position_tolerance && angle <= a.orientation_tolerance {
            self.last_linear = Vector3::zeros();
            self.last_angular = Vector3::zeros();
            *out = Command::Twist(Twist::ZERO);
            return Ok(StepStatus::Done);
        }
        // Limit the change of the commanded velocity.
        let limit = |desired: Vector3<f64>, last: Vector3<f64>, max_change: f64| {
            let change = desired - last;
            let n = change.norm();
            if n > max_change { last + change * (max_change / n) } else { desired }
        };
        let linear = limit(linear, self.last_linear, a.max_linear_acceleration * ctx.dt_s);
        let angular = limit(angular, self.last_angular, a.max_angular_acceleration * ctx.dt_s);
        self.last_linear = linear;
        self.last_angular = angular;
        *out = Command::Twist(Twist { linear: linear.into(), angular: angular.into() });
        Ok(StepStatus::Running)
    }

    fn attributes_mut(&mut self) -> Option<&mut MoveToPoseAttributes> {
        Some(&mut self.attributes)
    }

    /// Re-reads the waypoints; refuses a count of orientations that is
    /// neither zero nor one per position.
    fn attributes_changed(&mut self) -> Result<(), PluginError> {
        // Into the buffers it has: a change of a number allocates nothing here.
        let a = &self.attributes;
        self.positions.clear();
        self.positions.extend(a.positions.chunks_exact(3).map(|p| Vector3::new(p[0], p[1], p[2])));
        self.orientations.clear();
        for q in a.orientations.chunks_exact(4) {
            self.orientations.push(match q {
                [0.0, 0.0, 0.0, 0.0] => None,
                _ => Some(quaternion([q[0], q[1], q[2], q[3]])?),
            });
        }
        if !self.orientations.is_empty() && self.orientations.len() != self.positions.len() {
            return Err(PluginError::new(format!(
                "{} orientations for {} positions: give one per position, or none",
                self.orientations.len(),
                self.positions.len()
            )));
        }
        // A shorter list while running: head for its last waypoint.
        self.next = self.next.min(self.positions.len().saturating_sub(1));
        Ok(())
    }
}

/// Holds the arm still: zero twist, done at once. The arm controller of states
/// without a trajectory.
#[derive(Debug, Clone, Default)]
pub struct HoldPosition;

impl Component for HoldPosition {
    const ID: &'static str = "common.hold_position";
    const DOC: &'static str = "Holds the arm where it is (zero twist).";
    type Attributes = ();
}

impl PrimitiveController for HoldPosition {
    const ACTUATOR: &'static str = ARM;

    fn build(_attributes: (), _inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self)
    }

    fn step(
        &mut self,
        _frame: &SensorFrame<'_>,
        _ctx: &TickContext,
        out: &mut Command,
    ) -> Result<StepStatus, PluginError> {
        *out = Command::Twist(Twist::ZERO);
        Ok(StepStatus::Done)
    }
}

#[cfg(test)]
mod tests {
    use eima_plugin_api::{AttrValue, AttributeSet, ChannelSlot, controller_box};

    use super::*;

    /// `arm.pose`, the one channel it reads, alone in the frame.
    const SLOTS: [ChannelSlot; 1] = [ChannelSlot { index: 0, offset: 0, len: 7 }];

    fn inputs() -> Inputs<'static> {
        Inputs::new(CartesianMoveToPose::ID, CartesianMoveToPose::READS, &SLOTS)
    }

    fn build(positions: &[f64], orientations: &[f64]) -> CartesianMoveToPose {
        let given = AttributeSet::new()
            .with("positions", AttrValue::Vector(positions.to_vec().into()))
            .with("orientations", AttrValue::Vector(orientations.to_vec().into()))
            .with("max_linear_speed", AttrValue::Number(0.2));
        CartesianMoveToPose::build(MoveToPoseAttributes::parse(&given).unwrap(), &inputs()).unwrap()
    }

    /// Integrates the commanded twist as a perfect arm would, so the test
    /// checks where the controller really takes the tool.
    fn run(c: &mut CartesianMoveToPose, start: [f64; 7], ticks: usize) -> ([f64; 7], usize, f64) {
        run_sampled(c, start, ticks, 1)
    }

    /// [`run`] with the pose published every `period` ticks only (the
    /// PA-10's servo answers every 2 ms, the control tick is 1 ms).
    fn run_sampled(
        c: &mut CartesianMoveToPose,
        start: [f64; 7],
        ticks: usize,
        period: usize,
    ) -> ([f64; 7], usize, f64) {
        let dt = 0.001;
        let mut pose = start;
        let mut published = start;
        let mut max_speed: f64 = 0.0;
        c.enter(&TickContext::default()).unwrap();
        for tick in 0..ticks {
            if tick % period == 0 {
                published = pose;
            }
            let frame = SensorFrame::new(&published, &[0.0]);
            let ctx = TickContext { tick: tick as u64, dt_s: dt, ..Default::default() };
            let mut out = Command::None;
            let status = c.step(&frame, &ctx, &mut out).unwrap();
            if status == StepStatus::Done {
                return (pose, tick, max_speed);
            }
            let t = *out.twist().expect("a twist");
            max_speed = max_speed.max(Vector3::from(t.linear).norm());
            for (p, v) in pose.iter_mut().zip(t.linear) {
                *p += v * dt;
            }
            let q = quaternion([pose[3], pose[4], pose[5], pose[6]]).unwrap();
            let w = Vector3::from(t.angular);
            let dq = UnitQuaternion::from_scaled_axis(w * dt);
            let q = dq * q;
            pose[3..7].copy_from_slice(&[q.i, q.j, q.k, q.w]);
        }
        (pose, ticks, max_speed)
    }

    #[test]
    fn reaches_the_last_waypoint_within_tolerance_and_speed_limit() {
        let mut c = build(&[0.5, 0.1, 0.3, 0.5, 0.1, 0.2], &[]);
        let (pose, ticks, max_speed) = run(&mut c, [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0], 20_000);
        assert!(ticks < 20_000, "never done");
        let err = (Vector3::new(pose[0], pose[1], pose[2]) - Vector3::new(0.5, 0.1, 0.2)).norm();
        assert!(err <= 1e-3, "final error {err}");
        assert!(max_speed <= 0.2 + 1e-12, "speed {max_speed}");
        // Orientation kept: identity at the start, identity at the end.
        assert!(pose[6].abs() > 1.0 - 1e-9, "orientation drifted: {pose:?}");
    }

    #[test]
    fn the_commanded_velocity_never_jumps() {
        let mut c = build(&[0.6, 0.0, 0.3], &[]);
        let dt = 0.001;
        let mut pose = [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0];
        let mut last = Vector3::zeros();
        let (mut ticks, mut fastest) = (0, 0.0_f64);
        c.enter(&TickContext::default()).unwrap();
        for tick in 0..5000 {
            let frame = SensorFrame::new(&pose, &[0.0]);
            let ctx = TickContext { tick, dt_s: dt, ..Default::default() };
            let mut out = Command::None;
            if c.step(&frame, &ctx, &mut out).unwrap() == StepStatus::Done {
                break;
            }
            let v = Vector3::from(out.twist().expect("a twist").linear);
            assert!((v - last).norm() <= 0.5 * dt + 1e-12, "tick {tick}: jump {}", (v - last).norm());
            last = v;
            ticks += 1;
            fastest = fastest.max(v.norm());
            for (p, v) in pose.iter_mut().zip(out.twist().expect("a twist").linear) {
                *p += v * dt;
            }
        }
        // The move happened: it accelerated to its speed limit and arrived.
        assert!(ticks > 500 && ticks < 5000, "{ticks} ticks");
        assert!((fastest - 0.2).abs() < 1e-9, "fastest {fastest} m/s");
    }

    #[test]
    fn turns_to_the_waypoint_orientation() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // 90° about z.
        let mut c = build(&[0.4, 0.0, 0.3], &[0.0, 0.0, s, s]);
        let (pose, ticks, _) = run(&mut c, [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0], 20_000);
        assert!(ticks < 20_000);
        let q = quaternion([pose[3], pose[4], pose[5], pose[6]]).unwrap();
        let target = quaternion([0.0, 0.0, s, s]).unwrap();
        assert!(q.angle_to(&target) <= 0.01, "{}", q.angle_to(&target));
    }

    /// Regression (issue 15, item 11): a turn about z on the way, the turned
    /// orientation given to the middle and the last of three waypoints, as
    /// `lift_object` carrying the bottle. The turn used to be made at the full
    /// angular speed while the position took its time: the orientation came
    /// early, overshot by ω²/2α (no braking towards a waypoint that is not the
    /// last) and swung around it, the position swung around its waypoint, and
    /// the middle waypoint, which needs both at once, was missed for ever at
    /// about one angle in ten (here 8°, 28°, 48°, 68°, 88° among others; on
    /// the PA-10 20°, 40°, 60°, 80°). Position and orientation now arrive
    /// together, at every angle.
    #[test]
    fn a_turn_on_the_way_arrives_with_the_position_at_every_angle() {
        for period in [1, 2] {
            for k in 0..=45 {
                let yaw = f64::from(2 * k).to_radians();
                let (s, w) = (0.5 * yaw).sin_cos();
                let mut c = build(
                    &[0.45, 0.0, 0.23, 0.45, 0.1, 0.23, 0.45, 0.2, 0.23],
                    &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, s, w, 0.0, 0.0, s, w],
                );
                c.attributes.max_linear_speed = 0.05;
                let (pose, ticks, _) = run_sampled(&mut c, [0.45, 0.0, 0.23, 0.0, 0.0, 0.0, 1.0], 15_000, period);
                assert!(ticks < 15_000, "{}°, pose every {period} ms: never done, at {pose:?}", yaw.to_degrees());
                let q = quaternion([pose[3], pose[4], pose[5], pose[6]]).unwrap();
                let target = quaternion([0.0, 0.0, s, w]).unwrap();
                assert!(q.angle_to(&target) <= 0.01, "{}°: {}", yaw.to_degrees(), q.angle_to(&target));
                let p = Vector3::new(pose[0], pose[1], pose[2]);
                assert!((p - Vector3::new(0.45, 0.2, 0.23)).norm() <= 1e-3, "{}°: {p}", yaw.to_degrees());
            }
        }
    }

    #[test]
    fn refuses_a_pose_channel_without_sample() {
        let mut c = build(&[0.5, 0.0, 0.3], &[]);
        let frame = SensorFrame::new(&[], &[]);
        let mut out = Command::None;
        let e = c.step(&frame, &TickContext::default(), &mut out).unwrap_err();
        assert!(e.message.contains("arm.pose"));
    }

    #[test]
    fn refuses_mismatched_orientation_count() {
        let given = AttributeSet::new()
            .with("positions", AttrValue::Vector(vec![0.5, 0.0, 0.3, 0.5, 0.0, 0.2].into()))
            .with("orientations", AttrValue::Vector(vec![0.0, 0.0, 0.0, 1.0].into()));
        let attrs = MoveToPoseAttributes::parse(&given).unwrap();
        let e = CartesianMoveToPose::build(attrs, &inputs()).unwrap_err();
        assert!(e.message.contains("1 orientations for 2 positions"), "{e}");
    }

    /// Every attribute may change while running, through the slow interface
    /// (the ABI shim the runtime calls): the waypoints are re-read, and a
    /// change that breaks the orientation count is refused and undone.
    #[test]
    fn attributes_change_while_running_and_a_bad_count_is_undone() {
        let mut c = controller_box(build(&[0.5, 0.0, 0.3, 0.5, 0.1, 0.3], &[]));
        let index = |name| CartesianMoveToPose::descriptor().attribute_index(name).unwrap() as u32;
        let pose = [0.5, 0.1, 0.3, 0.0, 0.0, 0.0, 1.0]; // at the second waypoint
        let frame = SensorFrame::new(&pose, &[0.0]);
        let ctx = TickContext { dt_s: 0.001, ..Default::default() };
        let mut out = Command::None;
        c.enter(&ctx).unwrap();
        assert_eq!(c.step(&frame, &ctx, &mut out).unwrap(), StepStatus::Running, "on its way to the first");

        let e =
            c.set_attribute(index("orientations"), &AttrValue::Vector(vec![0.0, 0.0, 0.0, 1.0].into())).unwrap_err();
        assert!(e.message.contains("1 orientations for 2 positions"), "{e}");
        // Undone: the two waypoints without orientation still hold.
        assert_eq!(c.step(&frame, &ctx, &mut out).unwrap(), StepStatus::Running);

        // One waypoint, where the tool is: done at once, and with its
        // orientation (the one the tool has) too.
        c.set_attribute(index("positions"), &AttrValue::Vector(vec![0.5, 0.1, 0.3].into())).unwrap();
        assert_eq!(c.step(&frame, &ctx, &mut out).unwrap(), StepStatus::Done);
        c.set_attribute(index("orientations"), &AttrValue::Vector(vec![0.0, 0.0, 0.0, 1.0].into())).unwrap();
        assert_eq!(c.step(&frame, &ctx, &mut out).unwrap(), StepStatus::Done);
        c.set_attribute(index("max_linear_speed"), &AttrValue::Number(0.05)).unwrap();
    }

    /// A waypoint without orientation (`[0, 0, 0, 0]`) between given ones
    /// keeps the last one given; before any, the entry orientation.
    #[test]
    fn a_waypoint_without_orientation_keeps_the_last_one_given() {
        let (s, c) = (20f64.to_radians() / 2.0).sin_cos();
        let none = [0.0; 4];
        let z20 = [0.0, 0.0, s, c];
        let positions = [0.45, 0.0, 0.30, 0.45, 0.05, 0.30, 0.45, 0.10, 0.30];
        let mut m = build(&positions, &[none, z20, none].concat());
        let entry = [0.45, 0.0, 0.30, 0.0, 0.0, 0.0, 1.0];
        m.enter(&TickContext::default()).unwrap();
        let mut out = Command::None;
        m.step(&SensorFrame::new(&entry, &[0.0]), &TickContext { dt_s: 0.001, ..Default::default() }, &mut out)
            .unwrap();
        let identity = UnitQuaternion::identity();
        let turned = quaternion(z20).unwrap();
        assert!(m.target_orientation(0).unwrap().angle_to(&identity) < 1e-12);
        assert!(m.target_orientation(1).unwrap().angle_to(&turned) < 1e-12);
        assert!(m.target_orientation(2).unwrap().angle_to(&turned) < 1e-12);
        let (pose, ticks, _) = run(&mut m, entry, 20_000);
        assert!(ticks < 20_000, "never done");
        let q = quaternion([pose[3], pose[4], pose[5], pose[6]]).unwrap();
        assert!(q.angle_to(&turned) <= 0.01, "ends {}° from the 20° turn", q.angle_to(&turned).to_degrees());
    }
}
