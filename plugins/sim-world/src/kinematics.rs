//! Serial arms by standard Denavit–Hartenberg parameters, or by a chain of
//! fixed joint origins each followed by a rotation about its z (the form a
//! URDF gives, [`Arm::from_chain`]): forward kinematics, the geometric
//! Jacobian, the common Cartesian velocity interface by damped least
//! squares, and a numeric inverse.
//!
//! Everything is fixed-size (`N` joints known at compile time) so a velocity
//! step allocates nothing.

use std::cell::{Cell, RefCell};

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector6,
};

/// One joint: its standard DH row (`θ = q + theta_offset`), its position
/// limits and its speed limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhJoint {
    /// Offset along the previous z, m.
    pub d: f64,
    /// Length along the common normal, m.
    pub a: f64,
    /// Twist about the common normal, rad.
    pub alpha: f64,
    /// Added to the joint value to give θ, rad.
    pub theta_offset: f64,
    /// Lower position limit, rad.
    pub min: f64,
    /// Upper position limit, rad.
    pub max: f64,
    /// Speed limit, rad/s.
    pub max_speed: f64,
}

impl DhJoint {
    /// The joint's transform from frame i-1 to frame i at joint value `q`:
    /// Rz(θ) · Tz(d) · Tx(a) · Rx(α).
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        let theta = q + self.theta_offset;
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha);
        let (s, c) = theta.sin_cos();
        Isometry3::from_parts(Translation3::new(self.a * c, self.a * s, self.d), rz * rx)
    }
}

/// What one Cartesian velocity step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityStep {
    /// The factor (0–1) the joint velocity was scaled by so that no joint
    /// exceeds its speed limit or runs into its position limit.
    pub scale: f64,
    /// The smallest singular value of the Jacobian (distance from a singularity).
    pub min_singular_value: f64,
    /// The damping λ used (0 away from singularities).
    pub damping: f64,
    /// Whether some joint limited the step by its position limit.
    pub at_limit: bool,
}

/// A rigid transform as a rotation matrix and an origin (cheaper to chain
/// than quaternions).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

impl Frame {
    fn from_isometry(t: &Isometry3<f64>) -> Self {
        Frame { r: *t.rotation.to_rotation_matrix().matrix(), p: t.translation.vector }
    }

    /// Rz(θ) · Tz(d) · Tx(a) · Rx(α), with (sin θ, cos θ) given (the
    /// definition [`then_dh`](Self::then_dh) is tested against).
    #[cfg(test)]
    fn dh(j: &DhJoint, (sa, ca): (f64, f64), (st, ct): (f64, f64)) -> Self {
        Frame {
            r: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
            p: Vector3::new(j.a * ct, j.a * st, j.d),
        }
    }

    fn then(&self, next: &Frame) -> Frame {
        Frame { r: self.r * next.r, p: self.p + self.r * next.p }
    }

    /// Whether this frame turns about its x only: its rotation's first row
    /// and column are (r₀₀, 0, 0), the zeros exact (the identity, a URDF
    /// origin of roll only, a tool turned half a turn about x).
    fn turns_about_x(&self) -> bool {
        let r = &self.r;
        r[(0, 1)] == 0.0 && r[(0, 2)] == 0.0 && r[(1, 0)] == 0.0 && r[(2, 0)] == 0.0
    }

    /// [`then`](Self::then) for a `next` that [turns about x](Self::turns_about_x)
    /// only, without the products with its exact zeros: each entry is the
    /// general product's sum of the same products in the same order, less
    /// terms that are zero, so bit for bit its value (but for the sign of
    /// an entry that is exactly zero).
    fn then_about_x(&self, next: &Frame) -> Frame {
        let (c0, c1, c2) = (self.r.column(0), self.r.column(1), self.r.column(2));
        let n = &next.r;
        let x = c0 * n[(0, 0)];
        let y = c1 * n[(1, 1)] + c2 * n[(2, 1)];
        let z = c1 * n[(1, 2)] + c2 * n[(2, 2)];
        Frame { r: Matrix3::from_columns(&[x, y, z]), p: self.p + self.r * next.p }
    }

    /// `self.then(&Frame::dh(j, twist, theta))` by the DH frame's structure
    /// (a rotation about z, then one about x): with c₀, c₁, c₂ this frame's
    /// axes, u = cos θ c₀ + sin θ c₁ and v = cos θ c₁ − sin θ c₀, the axes
    /// become u, cos α v + sin α c₂, cos α c₂ − sin α v and the origin moves
    /// by a u + d c₂: half the multiplications of a general product.
    fn then_dh(&self, j: &DhJoint, (sa, ca): (f64, f64), (st, ct): (f64, f64)) -> Frame {
        let (c0, c1, c2) = (self.r.column(0), self.r.column(1), self.r.column(2));
        let u = c0 * ct + c1 * st;
        let v = c1 * ct - c0 * st;
        let y = v * ca + c2 * sa;
        let z = c2 * ca - v * sa;
        Frame { r: Matrix3::from_columns(&[u, y, z]), p: self.p + u * j.a + c2 * j.d }
    }

    /// This frame turned about its own z by θ, (sin θ, cos θ) given.
    fn then_rz(&self, (st, ct): (f64, f64)) -> Frame {
        let (c0, c1, c2) = (self.r.column(0), self.r.column(1), self.r.column(2));
        let u = c0 * ct + c1 * st;
        let v = c1 * ct - c0 * st;
        Frame { r: Matrix3::from_columns(&[u, v, c2.into()]), p: self.p }
    }

    fn to_isometry(self) -> Isometry3<f64> {
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r));
        Isometry3::from_parts(Translation3::from(self.p), rotation)
    }
}

/// sin and cos of an angle that changes a little at a time: exact `sin_cos`
/// at a base angle, and within [`SinCos::REACH`] of it the angle-addition
/// formulas with the small difference's sine and cosine by their series
/// (exact to rounding there: the first term left out is below 1e-18), so
/// an arm moving a millirad a tick costs a few multiplications a joint, not
/// a library call. Never more than one step from an exact value: no drift.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SinCos {
    base: f64,
    sin: f64,
    cos: f64,
    /// The last angle asked for and its answer (a joint or finger at rest
    /// asks for the same angle tick after tick).
    last: (f64, f64, f64),
}

impl SinCos {
    /// How far from the base the series is used, rad.
    const REACH: f64 = 0.01;

    pub(crate) const fn new() -> Self {
        SinCos { base: f64::NAN, sin: f64::NAN, cos: f64::NAN, last: (f64::NAN, f64::NAN, f64::NAN) }
    }

    /// (sin x, cos x).
    pub(crate) fn at(&mut self, x: f64) -> (f64, f64) {
        if x == self.last.0 {
            return (self.last.1, self.last.2);
        }
        let d = x - self.base;
        let (s, c) = if d.abs() > Self::REACH || d.is_nan() {
            (self.sin, self.cos) = x.sin_cos();
            self.base = x;
            (self.sin, self.cos)
        } else {
            let d2 = d * d;
            // (Horner's form, by reciprocals: a division costs a dozen multiplications.)
            let sd = d * (1.0 - d2 * (1.0 / 6.0) * (1.0 - d2 * (1.0 / 20.0) * (1.0 - d2 * (1.0 / 42.0))));
            let cd = 1.0 - d2 * 0.5 * (1.0 - d2 * (1.0 / 12.0) * (1.0 - d2 * (1.0 / 30.0)));
            (self.sin * cd + self.cos * sd, self.cos * cd - self.sin * sd)
        };
        self.last = (x, s, c);
        (s, c)
    }
}

/// Below this smallest singular value of the Jacobian the least-squares
/// inverse is damped (m per rad; about 5 cm of lever).
const SINGULAR_REGION: f64 = 0.05;
/// Far from a singularity (σ_min above twice the damped region), the
/// steps between two estimates of σ_min (with a [servo
/// cycle](Arm::set_servo_cycle), the cycles: the least squares are made once a cycle).
const SIGMA_REFRESH: u32 = 10;
/// The damping at a singularity.
const MAX_DAMPING: f64 = 0.05;
/// The deceleration a joint may use to stop before its limit, rad/s².
const LIMIT_BRAKING: f64 = 4.0;
/// Gain of the null-space motion away from the joint limits (redundant arms), 1/s.
const NULL_SPACE_GAIN: f64 = 0.5;

/// The speed from which joint `j` can still stop within `room` (rad, ≥ 0)
/// of its limit, braking at [`LIMIT_BRAKING`] or within one step `dt`, and
/// at most its speed limit: `min(max_speed, √(2 b room), room / dt)`. Far
/// from the limit that is the speed limit, known without a square root or
/// division (bit for bit the formula's value; the margin keeps the shortcut
/// on the safe side of the rounding of its threshold).
#[inline]
fn allowed_speed(j: &DhJoint, room: f64, dt: f64) -> f64 {
    let far = (1.0 + 1e-12) * j.max_speed * (j.max_speed / (2.0 * LIMIT_BRAKING)).max(dt);
    if room >= far { j.max_speed } else { j.max_speed.min((2.0 * LIMIT_BRAKING * room).sqrt().min(room / dt)) }
}

/// A joint's range middle and the null-space gain towards it: the motion
/// q̇₀ = −k (q − mid), k growing as the range narrows.
fn centring(j: &DhJoint) -> (f64, f64) {
    let mid = 0.5 * (j.min + j.max);
    let half = 0.5 * (j.max - j.min);
    // (A joint with no range has nowhere to be centred: no motion.)
    let gain = if half > 0.0 { -NULL_SPACE_GAIN / (half * half) * half.min(1.0) } else { 0.0 };
    (mid, gain)
}

/// A constant frame of a chain (a joint's origin, the flange, the tool) and
/// whether it [turns about x](Frame::turns_about_x) only.
#[derive(Debug, Clone, Copy)]
struct Fixed {
    frame: Frame,
    about_x: bool,
}

impl Fixed {
    fn new(t: &Isometry3<f64>) -> Self {
        let frame = Frame::from_isometry(t);
        Fixed { frame, about_x: frame.turns_about_x() }
    }

    /// `t` followed by this frame.
    #[inline]
    fn after(&self, t: &Frame) -> Frame {
        if self.about_x { t.then_about_x(&self.frame) } else { t.then(&self.frame) }
    }
}

/// How an arm's joints are laid out.
#[derive(Debug, Clone, Copy)]
enum Layout<const N: usize> {
    /// Standard DH: frame i = frame i−1 · Rz(θᵢ) Tz(d) Tx(a) Rx(α); joint i
    /// turns about frame i−1's z; the last frame is the flange.
    Dh,
    /// A chain: frame i = frame i−1 · originᵢ · Rz(qᵢ + offset); joint i turns
    /// about frame i's own z; the flange is `flange` after frame N.
    Chain { origins: [Fixed; N], flange: Fixed },
}

/// A serial arm of `N` revolute joints, its base in the world and its tool
/// (the tool centre point) on the flange.
#[derive(Debug, Clone)]
pub struct Arm<const N: usize> {
    layout: Layout<N>,
    joints: [DhJoint; N],
    /// sin α, cos α of each joint (constant, so computed once).
    twist: [(f64, f64); N],
    base: Isometry3<f64>,
    base_frame: Frame,
    tool: Isometry3<f64>,
    tool_frame: Fixed,
    /// The last estimate of J Jᵀ's least eigenvector: inverse iteration
    /// started from it converges in a few solves, the arm having moved little.
    least_direction: Cell<Vector6<f64>>,
    /// The last σ_min estimate and how many steps ago it was made.
    last_sigma: Cell<(f64, u32)>,
    /// The last chain computed and its joint values: a driver asks for the
    /// pose, the Jacobian and the frame origins at one configuration several
    /// times a tick.
    /// (NaN joint values before the first: never equal to any.)
    last_chain: RefCell<([f64; N], [Frame; N])>,
    /// The tool centre point's pose at the last chain's joints, once asked
    /// for (a driver moves the arm, then asks for the tool to step the hand
    /// and again to publish it).
    last_tool: Cell<Option<Isometry3<f64>>>,
    /// Each joint's θ's sine and cosine, near the last exact ones.
    joint_trig: RefCell<[SinCos; N]>,
    /// The base's inverse, for the flange in the base frame.
    base_inverse: Frame,
    /// Each joint's range middle and null-space gain towards it (redundant arms).
    centring: [(f64, f64); N],
    /// The servo cycle over which a velocity step's damped least squares is
    /// kept, s (0: made anew every step; see [`Arm::set_servo_cycle`]).
    servo_cycle: f64,
    /// The damped least squares of the current servo cycle.
    resolved: RefCell<Option<Resolved<N>>>,
}

/// The damped least squares of one servo cycle: the Jacobian at the cycle's
/// start, the factor of J Jᵀ + λ² I, what the step reports of them, the
/// time since they were made, s, and the joints the cycle's last step left
/// (a step from any others makes them anew).
#[derive(Debug, Clone, Copy)]
struct Resolved<const N: usize> {
    jac: SMatrix<f64, 6, N>,
    chol: Chol6,
    sigma_min: f64,
    damping: f64,
    since: f64,
    q: [f64; N],
}

impl<const N: usize> Arm<N> {
    /// An arm from its DH table, placed at `base`, with `tool` on its flange.
    pub fn new(joints: [DhJoint; N], base: Isometry3<f64>, tool: Isometry3<f64>) -> Self {
        Self {
            layout: Layout::Dh,
            twist: joints.map(|j| j.alpha.sin_cos()),
            joints,
            base_frame: Frame::from_isometry(&base),
            base,
            tool_frame: Fixed::new(&tool),
            tool,
            least_direction: Cell::new(Vector6::from_element(1.0 / 6.0_f64.sqrt())),
            last_sigma: Cell::new((0.0, 0)),
            last_chain: RefCell::new(([f64::NAN; N], [Frame::from_isometry(&base); N])),
            last_tool: Cell::new(None),
            joint_trig: RefCell::new([SinCos::new(); N]),
            base_inverse: Frame::from_isometry(&base.inverse()),
            centring: joints.map(|j| centring(&j)),
            servo_cycle: 0.0,
            resolved: RefCell::new(None),
        }
    }

    /// Makes [`velocity_step`](Self::velocity_step)'s damped least squares
    /// (the Jacobian, the factor of J Jᵀ + λ² I and the damping) once per
    /// `period` s, the arm controller's servo cycle, as the controller
    /// does, instead of every step (0, the default: every step). Every step
    /// still resolves its own twist, through the least squares of its
    /// cycle: the joint velocity follows the commanded twist tick by tick,
    /// off by the Jacobian's change over one cycle (a few millirad of
    /// motion: a few tenths of a percent of the speed), and the tool's pose
    /// stays the forward kinematics of the joints, exact. (Holding the
    /// joint *velocities* over a cycle instead steps the tool's velocity
    /// once a cycle: the acceleration spikes that makes slipped a PA-10
    /// grasp of 1.5× the believed mass.) A cycle is a whole number of
    /// steps: the nearest to `period`, at least one.
    pub fn set_servo_cycle(&mut self, period: f64) {
        self.servo_cycle = period.max(0.0);
        *self.resolved.get_mut() = None;
    }

    /// An arm from a chain of joints (what a URDF gives, [`crate::UrdfChain`]):
    /// joint i's frame is the previous one moved by `origins[i]`, then turned
    /// about its own z by qᵢ + `limits[i].theta_offset`; the flange is
    /// `flange` after the last joint's frame. Of `limits` only the offsets,
    /// position and speed limits are used (their `d`, `a`, `alpha` are
    /// ignored: set them to 0).
    pub fn from_chain(
        origins: [Isometry3<f64>; N],
        limits: [DhJoint; N],
        flange: Isometry3<f64>,
        base: Isometry3<f64>,
        tool: Isometry3<f64>,
    ) -> Self {
        let joints = limits.map(|j| DhJoint { d: 0.0, a: 0.0, alpha: 0.0, ..j });
        Self {
            layout: Layout::Chain { origins: origins.map(|o| Fixed::new(&o)), flange: Fixed::new(&flange) },
            ..Self::new(joints, base, tool)
        }
    }

    /// The joint table: the DH rows, or (an arm [from a chain](Self::from_chain))
    /// the offsets and limits alone.
    pub fn joints(&self) -> &[DhJoint; N] {
        &self.joints
    }

    /// The robot's base in the world.
    pub fn base(&self) -> &Isometry3<f64> {
        &self.base
    }

    /// The tool centre point in the flange frame.
    pub fn tool(&self) -> &Isometry3<f64> {
        &self.tool
    }

    /// Replaces joint `i`'s position limits and speed limit (a manifest's
    /// correction of the datasheet figures).
    pub fn set_limits(&mut self, i: usize, min: f64, max: f64, max_speed: f64) {
        let j = &mut self.joints[i];
        (j.min, j.max, j.max_speed) = (min, max, max_speed);
        self.centring[i] = centring(j);
    }

    /// The frames after each joint (1…N; the last is the flange), world
    /// frame, as rotation matrices and origins: one sine and cosine per
    /// joint, the cheapest form for the Jacobian.
    /// (The closures given here never call back into the cache, so the
    /// `RefCell` is never borrowed twice.)
    fn with_chain<R>(&self, q: &[f64; N], f: impl FnOnce(&[Frame; N]) -> R) -> R {
        let mut cache = self.last_chain.borrow_mut();
        let (at, frames) = &mut *cache;
        if at != q {
            let mut t = self.base_frame;
            let mut trig = self.joint_trig.borrow_mut();
            match &self.layout {
                Layout::Dh => {
                    for (i, (j, qi)) in self.joints.iter().zip(q).enumerate() {
                        t = t.then_dh(j, self.twist[i], trig[i].at(qi + j.theta_offset));
                        frames[i] = t;
                    }
                }
                Layout::Chain { origins, .. } => {
                    for (i, (j, qi)) in self.joints.iter().zip(q).enumerate() {
                        t = origins[i].after(&t).then_rz(trig[i].at(qi + j.theta_offset));
                        frames[i] = t;
                    }
                }
            }
            *at = *q;
            self.last_tool.set(None);
        }
        f(frames)
    }

    /// The flange, world frame, from the chain's frames.
    fn flange_of(&self, frames: &[Frame; N]) -> Frame {
        match &self.layout {
            Layout::Dh => frames[N - 1],
            Layout::Chain { flange, .. } => flange.after(&frames[N - 1]),
        }
    }

    /// The frames 1…N with the last replaced by the flange (a chain's
    /// flange lies beyond its last joint's frame; a DH arm's is that frame).
    fn shown_frames(&self, frames: &[Frame; N]) -> [Frame; N] {
        let mut out = *frames;
        out[N - 1] = self.flange_of(frames);
        out
    }

    /// The flange in the robot's base frame.
    pub fn flange_in_base(&self, q: &[f64; N]) -> Isometry3<f64> {
        self.with_chain(q, |frames| self.base_inverse.then(&self.flange_of(frames)).to_isometry())
    }

    /// The tool centre point in the world.
    pub fn tool_in_world(&self, q: &[f64; N]) -> Isometry3<f64> {
        self.with_chain(q, |frames| self.tool_of(frames))
    }

    /// The tool from the chain's frames (computed once per chain).
    fn tool_of(&self, frames: &[Frame; N]) -> Isometry3<f64> {
        if let Some(tool) = self.last_tool.get() {
            return tool;
        }
        let tool = self.tool_frame.after(&self.flange_of(frames)).to_isometry();
        self.last_tool.set(Some(tool));
        tool
    }

    /// The tool centre point in the world and the origins of the joint
    /// frames 1…N (the last is the flange), from one pass over the chain.
    pub fn tool_and_origins(&self, q: &[f64; N]) -> (Isometry3<f64>, [Point3<f64>; N]) {
        self.with_chain(q, |frames| {
            let mut origins = frames.map(|f| Point3::from(f.p));
            origins[N - 1] = Point3::from(self.flange_of(frames).p);
            (self.tool_of(frames), origins)
        })
    }

    /// The joint frames 1…N (the last is the flange), world frame. (For an
    /// arm from a URDF chain, frames 1…N−1 are the links' frames.)
    pub fn frames(&self, q: &[f64; N]) -> [Isometry3<f64>; N] {
        self.with_chain(q, |frames| self.shown_frames(frames).map(Frame::to_isometry))
    }

    /// The origins of the joint frames 1…N (the last is the flange), world frame.
    pub fn frame_origins(&self, q: &[f64; N]) -> [Point3<f64>; N] {
        self.with_chain(q, |frames| self.shown_frames(frames).map(|f| Point3::from(f.p)))
    }

    /// The geometric Jacobian at the tool centre point, world frame: rows
    /// 0–2 linear, 3–5 angular velocity per unit joint speed.
    pub fn jacobian(&self, q: &[f64; N]) -> SMatrix<f64, 6, N> {
        self.with_chain(q, |frames| self.jacobian_of(frames))
    }

    fn jacobian_of(&self, frames: &[Frame; N]) -> SMatrix<f64, 6, N> {
        let flange = self.flange_of(frames);
        let tip = flange.p + flange.r * self.tool.translation.vector;
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        for i in 0..N {
            // The frame whose z is joint i's axis: the one before it (DH),
            // or its own (a chain: the turn about z keeps z and the origin).
            let before = match &self.layout {
                Layout::Dh if i == 0 => self.base_frame,
                Layout::Dh => frames[i - 1],
                Layout::Chain { .. } => frames[i],
            };
            let z: Vector3<f64> = before.r.column(2).into();
            let v = z.cross(&(tip - before.p));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        jac
    }

    /// Whether every joint value lies within its limits.
    pub fn within_limits(&self, q: &[f64; N]) -> bool {
        self.joints.iter().zip(q).all(|(j, v)| *v >= j.min && *v <= j.max)
    }

    /// One step of the common Cartesian velocity interface: the joint motion
    /// that best realises the world-frame `twist` (linear m/s, angular
    /// rad/s, at the tool centre point) over `dt`, applied to `q`.
    ///
    /// Damped least squares with a damping that grows only near a
    /// singularity, so the arm slows there instead of jumping; for a
    /// redundant arm (N > 6) a null-space motion away from the joint
    /// limits. The joint velocity is then scaled as a whole (the Cartesian
    /// direction is kept) so that no joint exceeds its speed limit and every
    /// joint can still brake before its position limit; `q` never leaves
    /// the limits. With a [servo cycle](Self::set_servo_cycle), the least
    /// squares (and the σ_min estimate, ten cycles apart far
    /// from a singularity) are made at a cycle's first step and used by
    /// the rest.
    pub fn velocity_step(&self, q: &mut [f64; N], twist: &Vector6<f64>, dt: f64) -> VelocityStep {
        // (Within the cycle while the next step ends less than half a step
        // past its end: a cycle of 7.1 ms is 7 steps of 1 ms, one of 2 ms is 2.)
        // (And from the joints the cycle's last step left: joints set
        // otherwise, even within the cycle, get least squares of their own.)
        if let Some(res) = self.resolved.borrow_mut().as_mut()
            && res.since + dt < self.servo_cycle - 0.5 * dt
            && res.q.iter().zip(q.iter()).all(|(a, b)| a.to_bits() == b.to_bits())
        {
            res.since += dt;
            let dq = self.resolve(&res.jac, &res.chol, q, twist);
            let step = self.limited_step(q, &dq, dt, res.sigma_min, res.damping);
            res.q = *q;
            return step;
        }
        let jac = self.jacobian(q);
        let jjt = gram(&jac);
        // (One factor, refactored in place if damped: no copies of it.)
        let mut chol = Chol6 { l: [[0.0; 6]; 6] };
        if !chol.factor(&jjt, 1e-12) {
            return VelocityStep { scale: 0.0, min_singular_value: 0.0, damping: MAX_DAMPING, at_limit: false };
        }
        // Far from a singularity the estimate is refreshed every few steps
        // only (σ_min changes slowly as the arm moves); near one, every step.
        // (With a servo cycle, read "cycle" for "step".)
        let (last_sigma, age) = self.last_sigma.get();
        let sigma_min = if last_sigma > 2.0 * SINGULAR_REGION && age < SIGMA_REFRESH {
            self.last_sigma.set((last_sigma, age + 1));
            last_sigma
        } else {
            let mut direction = self.least_direction.get();
            let sigma = smallest_singular_value(&jjt, &chol, &mut direction, 2);
            self.least_direction.set(direction);
            self.last_sigma.set((sigma, 0));
            sigma
        };
        let damping = if sigma_min >= SINGULAR_REGION {
            0.0
        } else {
            MAX_DAMPING * (1.0 - (sigma_min / SINGULAR_REGION).powi(2)).sqrt()
        };
        if damping > 0.0 && !chol.factor(&jjt, damping * damping + 1e-12) {
            return VelocityStep { scale: 0.0, min_singular_value: sigma_min, damping, at_limit: false };
        }
        let dq = self.resolve(&jac, &chol, q, twist);
        let step = self.limited_step(q, &dq, dt, sigma_min, damping);
        if self.servo_cycle > 0.0 {
            *self.resolved.borrow_mut() = Some(Resolved { jac, chol, sigma_min, damping, since: 0.0, q: *q });
        }
        step
    }

    /// The joint velocity that realises `twist` by the damped least squares
    /// of Jacobian `jac` (`chol` the factor of J Jᵀ + λ² I).
    fn resolve(&self, jac: &SMatrix<f64, 6, N>, chol: &Chol6, q: &[f64; N], twist: &Vector6<f64>) -> SVector<f64, N> {
        if N > 6 {
            // Null-space motion towards the middle of each joint's range,
            // projected so it does not disturb the tool: J⁺ v + (I − J⁺J) q̇₀,
            // in one solve as q̇₀ + J⁺ (v − J q̇₀).
            let q0 = SVector::<f64, N>::from_fn(|i, _| self.centring[i].1 * (q[i] - self.centring[i].0));
            q0 + jac.tr_mul(&chol.solve(&(twist - jac * q0)))
        } else {
            jac.tr_mul(&chol.solve(twist))
        }
    }

    /// Applies joint velocity `dq` over `dt`, scaled as a whole for the
    /// joints' speed and position limits.
    fn limited_step(
        &self,
        q: &mut [f64; N],
        dq: &SVector<f64, N>,
        dt: f64,
        sigma_min: f64,
        damping: f64,
    ) -> VelocityStep {
        if !dq.iter().all(|v| v.is_finite()) || !dt.is_finite() {
            // A non-finite twist (or step) moves nothing.
            return VelocityStep { scale: 0.0, min_singular_value: sigma_min, damping, at_limit: false };
        }
        let mut scale: f64 = 1.0;
        let mut at_limit = false;
        for (i, j) in self.joints.iter().enumerate() {
            let v = dq[i];
            if v.abs() < 1e-15 {
                continue;
            }
            // Room left in the direction of motion.
            let room = if v > 0.0 { j.max - q[i] } else { q[i] - j.min }.max(0.0);
            let allowed = allowed_speed(j, room, dt);
            if allowed < j.max_speed {
                at_limit |= allowed < v.abs();
            }
            if allowed < v.abs() {
                scale = scale.min(allowed / v.abs());
            }
        }
        for (i, j) in self.joints.iter().enumerate() {
            q[i] = (q[i] + dq[i] * scale * dt).clamp(j.min, j.max);
        }
        VelocityStep { scale, min_singular_value: sigma_min, damping, at_limit }
    }

    /// A joint configuration that puts the tool centre point at `target`
    /// (world frame), found by Levenberg–Marquardt from `seed`; `None` if it
    /// does not converge to 1e-10 within the limits.
    pub fn inverse(&self, target: &Isometry3<f64>, seed: &[f64; N]) -> Option<[f64; N]> {
        let mut q = *seed;
        let mut lambda = 1e-3;
        let mut err = self.pose_error(target, &q);
        for _ in 0..500 {
            if err.norm() < 1e-12 {
                break;
            }
            let jac = self.jacobian(&q);
            let jjt = jac * jac.transpose() + SMatrix::<f64, 6, 6>::identity() * lambda;
            let step: SVector<f64, N> = jac.transpose() * jjt.cholesky()?.solve(&err);
            let mut trial = q;
            for (i, j) in self.joints.iter().enumerate() {
                trial[i] = (q[i] + step[i]).clamp(j.min, j.max);
            }
            let trial_err = self.pose_error(target, &trial);
            if trial_err.norm() < err.norm() {
                q = trial;
                err = trial_err;
                lambda = (lambda * 0.3).max(1e-12);
            } else {
                lambda *= 10.0;
                if lambda > 1e6 {
                    break;
                }
            }
        }
        (err.norm() < 1e-10 && self.within_limits(&q)).then_some(q)
    }

    /// The twist (position difference, rotation vector) from the tool's
    /// pose at `q` to `target`, world frame.
    fn pose_error(&self, target: &Isometry3<f64>, q: &[f64; N]) -> Vector6<f64> {
        let now = self.tool_in_world(q);
        let dp = target.translation.vector - now.translation.vector;
        let dr = (target.rotation * now.rotation.inverse()).scaled_axis();
        Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
    }
}

/// J Jᵀ of a 6 × `N` Jacobian, bit for bit nalgebra's `jac * jac.transpose()`
/// (each entry the products over the joints summed in order from the first),
/// each entry computed once (the matrix is symmetric) and without the
/// transpose's copy.
fn gram<const N: usize>(jac: &SMatrix<f64, 6, N>) -> Matrix6<f64> {
    let a = jac.as_slice(); // column-major: a[6 k + i] = J[i, k]
    let mut out = [[0.0; 6]; 6];
    for i in 0..6 {
        for j in 0..=i {
            let mut s = a[i] * a[j];
            for k in 1..N {
                s += a[6 * k + i] * a[6 * k + j];
            }
            out[i][j] = s;
            out[j][i] = s;
        }
    }
    Matrix6::from_fn(|i, j| out[j][i])
}

/// The Cholesky factor L (L Lᵀ = M + shift·I) of a 6 × 6 symmetric matrix,
/// computed and applied in nalgebra's order of operations (`Cholesky::new`
/// of `M + I * shift`, and its `solve`), so bit for bit its results, on
/// plain arrays: no views, no copies of the factor, no bounds checks.
#[derive(Debug, Clone, Copy)]
struct Chol6 {
    /// `l[c][r]`: column c, row r ≥ c.
    l: [[f64; 6]; 6],
}

impl Chol6 {
    /// The factor of `m + shift·I`; `None` where nalgebra's is (a zero or
    /// negative pivot: the matrix is not positive definite).
    #[cfg(test)]
    fn new(m: &Matrix6<f64>, shift: f64) -> Option<Self> {
        let mut c = Chol6 { l: [[0.0; 6]; 6] };
        c.factor(m, shift).then_some(c)
    }

    /// The factor of `m + shift·I` into this one's storage (a factor is
    /// never copied); false where nalgebra's has none (a zero or negative
    /// pivot: the matrix is not positive definite).
    // (Indexed loops: iterators over the columns' tails compile to more
    // instructions here.)
    #[allow(clippy::needless_range_loop)]
    fn factor(&mut self, m: &Matrix6<f64>, shift: f64) -> bool {
        let l = &mut self.l;
        for (c, col) in l.iter_mut().enumerate() {
            for (r, v) in col.iter_mut().enumerate().skip(c) {
                // (The identity's zeros are added too: x + 0 is x but for −0.)
                *v = m[(r, c)] + if r == c { shift } else { 0.0 };
            }
        }
        for j in 0..6 {
            for k in 0..j {
                let f = -l[k][j];
                for i in j..6 {
                    l[j][i] += f * l[k][i];
                }
            }
            let d = l[j][j];
            // (nalgebra's `try_sqrt`: none of zero, a negative or NaN.)
            if d.is_nan() || d <= 0.0 {
                return false;
            }
            let s = d.sqrt();
            l[j][j] = s;
            for i in j + 1..6 {
                l[j][i] /= s;
            }
        }
        true
    }

    /// x with (M + shift·I) x = b.
    fn solve(&self, b: &Vector6<f64>) -> Vector6<f64> {
        let l = &self.l;
        let mut x = [b[0], b[1], b[2], b[3], b[4], b[5]];
        for i in 0..6 {
            let c = x[i] / l[i][i];
            x[i] = c;
            for r in i + 1..6 {
                x[r] += -c * l[i][r];
            }
        }
        for i in (0..6).rev() {
            let mut dot = 0.0;
            for r in i + 1..6 {
                dot += l[i][r] * x[r];
            }
            x[i] = (x[i] - dot) / l[i][i];
        }
        Vector6::from(x)
    }
}

/// The smallest singular value of a Jacobian from J Jᵀ and its Cholesky
/// factor, by inverse iteration from `direction` (updated): a few Cholesky solves, far cheaper than an
/// eigendecomposition, and an upper bound that is tight near a singularity
/// (where it matters). Zero if J Jᵀ is singular.
fn smallest_singular_value(jjt: &Matrix6<f64>, chol: &Chol6, direction: &mut Vector6<f64>, iterations: usize) -> f64 {
    let mut rayleigh = f64::INFINITY;
    for _ in 0..iterations {
        let w = chol.solve(direction);
        let n = w.norm();
        if !n.is_finite() || n == 0.0 {
            *direction = Vector6::from_element(1.0 / 6.0_f64.sqrt());
            return 0.0;
        }
        *direction = w / n;
        rayleigh = direction.dot(&(jjt * *direction));
    }
    rayleigh.max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Rng, pa10, rv3sb};

    fn random_q<const N: usize>(arm: &Arm<N>, rng: &mut Rng, margin: f64) -> [f64; N] {
        let mut q = [0.0; N];
        for (v, j) in q.iter_mut().zip(arm.joints()) {
            let lo = j.min.max(-3.0) + margin;
            let hi = j.max.min(3.0) - margin;
            *v = lo + (hi - lo) * rng.uniform();
        }
        q
    }

    fn forward_inverse_roundtrip<const N: usize>(arm: &Arm<N>) {
        let mut rng = Rng::new(7);
        let mut checked = 0;
        for _ in 0..400 {
            let q = random_q(arm, &mut rng, 0.05);
            let target = arm.tool_in_world(&q);
            // A seed near the answer, as a controller has it.
            let mut seed = q;
            for v in seed.iter_mut() {
                *v += 0.05 * (rng.uniform() - 0.5);
            }
            let Some(found) = arm.inverse(&target, &seed) else { continue };
            let back = arm.tool_in_world(&found);
            assert!((back.translation.vector - target.translation.vector).norm() < 1e-9);
            assert!(back.rotation.angle_to(&target.rotation) < 1e-9);
            assert!(arm.within_limits(&found));
            checked += 1;
        }
        assert!(checked >= 300, "only {checked} of 400 random reachable poses were solved");
    }

    #[test]
    fn rv3sb_forward_and_inverse_agree_to_1e_9() {
        forward_inverse_roundtrip(&rv3sb(Isometry3::identity(), Isometry3::identity()));
    }

    #[test]
    fn pa10_forward_and_inverse_agree_to_1e_9() {
        forward_inverse_roundtrip(&pa10(Isometry3::identity(), Isometry3::identity()));
    }

    fn jacobian_matches_finite_differences<const N: usize>(arm: &Arm<N>) {
        let mut rng = Rng::new(3);
        for _ in 0..50 {
            let q = random_q(arm, &mut rng, 0.01);
            let jac = arm.jacobian(&q);
            let t0 = arm.tool_in_world(&q);
            for i in 0..N {
                let h = 1e-7;
                let mut q1 = q;
                q1[i] += h;
                let t1 = arm.tool_in_world(&q1);
                let dv = (t1.translation.vector - t0.translation.vector) / h;
                let dw = (t1.rotation * t0.rotation.inverse()).scaled_axis() / h;
                for k in 0..3 {
                    assert!((jac[(k, i)] - dv[k]).abs() < 1e-5, "linear row {k} joint {i}");
                    assert!((jac[(k + 3, i)] - dw[k]).abs() < 1e-5, "angular row {k} joint {i}");
                }
            }
        }
    }

    #[test]
    fn the_smallest_singular_value_matches_the_eigendecomposition() {
        let arm = rv3sb(Isometry3::identity(), Isometry3::identity());
        let mut rng = Rng::new(11);
        for k in 0..200 {
            let mut q = random_q(&arm, &mut rng, 0.01);
            if k % 4 == 0 {
                q[4] = 1e-3 * (rng.uniform() - 0.5); // near the wrist singularity
            }
            let jac = arm.jacobian(&q);
            let jjt = jac * jac.transpose();
            let exact = jjt.symmetric_eigenvalues().min().max(0.0).sqrt();
            let mut cold = Vector6::from_element(1.0 / 6.0_f64.sqrt());
            let estimate = smallest_singular_value(&jjt, &Chol6::new(&jjt, 0.0).unwrap(), &mut cold, 12);
            assert!(estimate >= exact - 1e-9, "an upper bound: {estimate} < {exact}");
            // Where damping is decided (near a singularity) the estimate is tight.
            let slack = if exact < 2.0 * SINGULAR_REGION { 1.03 } else { 1.15 };
            assert!(estimate <= exact * slack + 1e-6, "{estimate} vs {exact}");
        }
    }

    #[test]
    fn the_structured_dh_product_is_the_general_one() {
        let mut rng = Rng::new(9);
        let arm = pa10(Isometry3::identity(), Isometry3::identity());
        for _ in 0..200 {
            let q = random_q(&arm, &mut rng, 0.0);
            let mut t = Frame::from_isometry(&Isometry3::rotation(Vector3::new(0.3, -1.1, 0.7)));
            for (j, qi) in arm.joints().iter().zip(q) {
                let (twist, theta) = (j.alpha.sin_cos(), (qi + j.theta_offset).sin_cos());
                let general = t.then(&Frame::dh(j, twist, theta));
                let structured = t.then_dh(j, twist, theta);
                assert!((general.r - structured.r).norm() < 1e-14 && (general.p - structured.p).norm() < 1e-14);
                t = structured;
            }
        }
    }

    #[test]
    fn small_steps_give_sine_and_cosine_to_rounding() {
        let mut t = SinCos::new();
        let mut x = 0.3;
        for k in 0..20_000 {
            x += if k % 1000 == 999 { 0.5 } else { 1e-3 * ((k % 7) as f64 - 3.0) };
            let (s, c) = t.at(x);
            assert!((s - x.sin()).abs() < 4e-16 && (c - x.cos()).abs() < 4e-16, "{x}: {s} {c}");
        }
    }

    // --- the speed-ups against plain reference implementations ---

    /// The chain as its definition gives it: each joint's
    /// [`DhJoint::transform`] (library sine and cosine, the general product)
    /// from the base.
    fn plain_frames<const N: usize>(arm: &Arm<N>, q: &[f64; N]) -> [Isometry3<f64>; N] {
        let mut t = *arm.base();
        let mut out = [t; N];
        for (f, (j, qi)) in out.iter_mut().zip(arm.joints().iter().zip(q)) {
            t *= j.transform(*qi);
            *f = t;
        }
        out
    }

    /// The geometric Jacobian by its definition, from [`plain_frames`].
    fn plain_jacobian<const N: usize>(arm: &Arm<N>, q: &[f64; N]) -> SMatrix<f64, 6, N> {
        let frames = plain_frames(arm, q);
        let tip = (frames[N - 1] * arm.tool()).translation.vector;
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        for i in 0..N {
            let before = if i == 0 { *arm.base() } else { frames[i - 1] };
            let z = before.rotation * Vector3::z();
            let v = z.cross(&(tip - before.translation.vector));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        jac
    }

    /// The largest difference of two poses: of their rotation matrices'
    /// entries and of their origins (m).
    fn pose_difference(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        let r = (a.rotation.to_rotation_matrix().matrix() - b.rotation.to_rotation_matrix().matrix()).amax();
        r.max((a.translation.vector - b.translation.vector).amax())
    }

    /// A joint step as a moving arm makes them: at rest (the same angle
    /// again), creeping, a millirad a tick, near the series' reach on either
    /// side, or a jump.
    fn random_step(rng: &mut Rng) -> f64 {
        let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        sign * match (rng.uniform() * 6.0) as u32 {
            0 => 0.0,
            1 => 1e-9 * rng.uniform(),
            2 => 2e-3 * rng.uniform(),
            3 => SinCos::REACH * (1.0 + 1e-3 * (rng.uniform() - 0.5)),
            4 => 0.5 * rng.uniform(),
            _ => SinCos::REACH * rng.uniform(),
        }
    }

    /// The DH product by structure, the chain's cache and the joints'
    /// series sine and cosine (claimed: to rounding) against the plain
    /// chain along random walks of both arms, placed anywhere with a tool:
    /// every frame, the tool, the flange in the base and the Jacobian agree
    /// to 1e-13 (m, or per unit; what rounding leaves is about 1e-15).
    #[test]
    fn the_chain_is_the_plain_dh_product_to_rounding_along_random_walks() {
        fn walk<const N: usize>(arm: &Arm<N>, rng: &mut Rng) -> f64 {
            let mut worst: f64 = 0.0;
            let mut q = random_q(arm, rng, 0.0);
            for _ in 0..3000 {
                for (v, j) in q.iter_mut().zip(arm.joints()) {
                    *v = (*v + random_step(rng)).clamp(j.min, j.max);
                }
                let plain = plain_frames(arm, &q);
                for (f, p) in arm.frames(&q).iter().zip(&plain) {
                    worst = worst.max(pose_difference(f, p));
                }
                worst = worst.max(pose_difference(&arm.tool_in_world(&q), &(plain[N - 1] * arm.tool())));
                let flange = arm.base().inverse() * plain[N - 1];
                worst = worst.max(pose_difference(&arm.flange_in_base(&q), &flange));
                worst = worst.max((arm.jacobian(&q) - plain_jacobian(arm, &q)).amax());
            }
            worst
        }
        let mut rng = Rng::new(20261217);
        for k in 0..4 {
            let base = Isometry3::new(
                Vector3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, 0.3 * rng.uniform()),
                Vector3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, 6.0 * rng.uniform() - 3.0),
            );
            let tool =
                Isometry3::new(Vector3::new(0.01, -0.02, 0.1 + 0.1 * rng.uniform()), Vector3::new(0.1, 0.0, 0.3));
            let worst = if k % 2 == 0 { walk(&pa10(base, tool), &mut rng) } else { walk(&rv3sb(base, tool), &mut rng) };
            assert!(worst <= 1e-13, "walk {k}: the chain is {worst:e} from the plain product");
        }
    }

    /// The series sine and cosine (claimed: exact to rounding) against the
    /// library's over random walks of angles anywhere in ±7 rad: within
    /// 4e-16 (two units in the last place of a value near 1).
    #[test]
    fn sine_and_cosine_near_the_last_exact_ones_are_the_library_ones_to_rounding() {
        let mut rng = Rng::new(41);
        let mut worst: f64 = 0.0;
        for _ in 0..50 {
            let mut t = SinCos::new();
            let mut x = 14.0 * rng.uniform() - 7.0;
            for _ in 0..4000 {
                x += random_step(&mut rng);
                let (s, c) = t.at(x);
                let (es, ec) = x.sin_cos();
                worst = worst.max((s - es).abs()).max((c - ec).abs());
            }
        }
        assert!(worst <= 4e-16, "{worst:e}");
    }

    /// [`SinCos`] before it kept its last answer: the claim (commit cc08aa6)
    /// is that answering a repeated angle from it changes nothing, bit for bit.
    #[derive(Clone, Copy)]
    struct UncachedSinCos {
        base: f64,
        sin: f64,
        cos: f64,
    }

    impl UncachedSinCos {
        fn at(&mut self, x: f64) -> (f64, f64) {
            let d = x - self.base;
            if d.abs() > SinCos::REACH || d.is_nan() {
                (self.sin, self.cos) = x.sin_cos();
                self.base = x;
                return (self.sin, self.cos);
            }
            let d2 = d * d;
            let sd = d * (1.0 - d2 * (1.0 / 6.0) * (1.0 - d2 * (1.0 / 20.0) * (1.0 - d2 * (1.0 / 42.0))));
            let cd = 1.0 - d2 * 0.5 * (1.0 - d2 * (1.0 / 12.0) * (1.0 - d2 * (1.0 / 30.0)));
            (self.sin * cd + self.cos * sd, self.cos * cd - self.sin * sd)
        }
    }

    /// Over random walks that stop often (the same angle again, and again),
    /// the last answer is what the computation gives, bit for bit. (One
    /// exception, not reachable by a joint, whose θ = q + offset is never
    /// −0.0: at x = −0.0 the uncached form answers sin −0.0 first and +0.0
    /// after, the cached one −0.0 each time: equal numbers, other bits.)
    #[test]
    fn a_repeated_angle_is_answered_bit_for_bit_as_computed() {
        let mut rng = Rng::new(43);
        for _ in 0..100 {
            let (mut cached, mut plain) =
                (SinCos::new(), UncachedSinCos { base: f64::NAN, sin: f64::NAN, cos: f64::NAN });
            let mut x = 14.0 * rng.uniform() - 7.0;
            for _ in 0..2000 {
                if rng.uniform() < 0.5 {
                    x += random_step(&mut rng);
                }
                let (a, b) = (cached.at(x), plain.at(x));
                assert_eq!((a.0.to_bits(), a.1.to_bits()), (b.0.to_bits(), b.1.to_bits()), "at {x}");
            }
        }
        let (mut cached, mut plain) = (SinCos::new(), UncachedSinCos { base: f64::NAN, sin: f64::NAN, cos: f64::NAN });
        for _ in 0..2 {
            assert_eq!(cached.at(-0.0), plain.at(-0.0));
        }
    }

    /// The joint-speed shortcut (claimed bit for bit, then given a margin)
    /// against the formula it skips, over random speed limits (down to ones
    /// below 8 dt, where the first form was an ulp off), steps, and rooms
    /// spread around the shortcut's threshold and anywhere: the same bits.
    #[test]
    fn the_joint_speed_shortcut_allows_what_the_formula_allows_bit_for_bit() {
        let arm = pa10(Isometry3::identity(), Isometry3::identity());
        let mut rng = Rng::new(47);
        let mut shortcut = 0;
        for k in 0..200_000 {
            let max_speed = match k % 4 {
                0 => 20.0 * rng.uniform(),
                1 => 8e-3 * rng.uniform(),
                2 => arm.joints()[k / 4 % 7].max_speed, // the PA-10's own
                _ => 1e-6 * rng.uniform(),
            };
            let dt = if k % 3 == 0 { 0.001 } else { 1e-4 + 1e-2 * rng.uniform() };
            let j = DhJoint { max_speed, ..arm.joints()[0] };
            let threshold = max_speed * (max_speed / (2.0 * LIMIT_BRAKING)).max(dt);
            let room = match k % 5 {
                0 => threshold * (1.0 + 1e-11 * (rng.uniform() - 0.5)),
                1 => f64::from_bits(threshold.to_bits() + (rng.next_u64() % 64)) - 32.0 * f64::EPSILON * threshold,
                2 => 10.0 * rng.uniform(),
                3 => threshold * 4.0 * rng.uniform(),
                _ => 0.0,
            }
            .max(0.0);
            let plain = max_speed.min((2.0 * LIMIT_BRAKING * room).sqrt().min(room / dt));
            let fast = allowed_speed(&j, room, dt);
            shortcut += usize::from(room >= (1.0 + 1e-12) * threshold);
            assert_eq!(fast.to_bits(), plain.to_bits(), "max_speed {max_speed}, dt {dt}, room {room}");
        }
        assert!(shortcut > 50_000, "the shortcut was taken {shortcut} times");
    }

    /// The redundant arm's one-solve step q̇₀ + J⁺(v − J q̇₀) (claimed
    /// equal to J⁺v + (I − J⁺J) q̇₀) against the textbook form with J⁺ =
    /// Jᵀ(J Jᵀ + λ²)⁻¹ from the plain Jacobian and an explicit inverse, at
    /// the step's own damping and scale, over random configurations and
    /// twists (some near the wrist singularity; a fresh arm each, so its σ_min
    /// is its own): each joint's motion in a 1 ms step agrees to 1e-10 of the
    /// largest joint motion (equal to rounding, amplified by J Jᵀ's
    /// condition: 1.6e-12 at worst here).
    #[test]
    fn the_null_space_step_is_the_textbook_projection_to_rounding() {
        let mut rng = Rng::new(53);
        let (mut damped, mut worst): (usize, f64) = (0, 0.0);
        for k in 0..2000 {
            let arm = pa10(Isometry3::identity(), Isometry3::identity());
            let mut q = random_q(&arm, &mut rng, 0.2);
            if k % 5 == 0 {
                q[5] = 1e-3 * (rng.uniform() - 0.5); // W1 near 0: the wrist singularity
            }
            let twist = Vector6::from_fn(|i, _| (rng.uniform() - 0.5) * if i < 3 { 0.2 } else { 1.0 });
            let dt = 0.001;
            let before = q;
            let step = arm.velocity_step(&mut q, &twist, dt);
            let jac = plain_jacobian(&arm, &before);
            let lambda2 = step.damping * step.damping + 1e-12;
            let inverse = (jac * jac.transpose() + Matrix6::identity() * lambda2).try_inverse().unwrap();
            let pseudo = jac.transpose() * inverse;
            let q0 = SVector::<f64, 7>::from_fn(|i, _| {
                let (mid, gain) = centring(&arm.joints()[i]);
                gain * (before[i] - mid)
            });
            let dq = pseudo * twist + (SMatrix::<f64, 7, 7>::identity() - pseudo * jac) * q0;
            for i in 0..7 {
                let j = arm.joints()[i];
                let expected = (before[i] + dq[i] * step.scale * dt).clamp(j.min, j.max);
                worst = worst.max((q[i] - expected).abs() / (dq.amax() * step.scale * dt).max(1e-300));
            }
            damped += usize::from(step.damping > 0.0);
        }
        assert!(worst <= 1e-10, "{worst:e} of the step");
        assert!(damped > 50, "the damped case was reached {damped} times");
    }

    #[test]
    fn jacobians_match_finite_differences() {
        jacobian_matches_finite_differences(&rv3sb(Isometry3::identity(), Isometry3::identity()));
        jacobian_matches_finite_differences(&pa10(Isometry3::identity(), Isometry3::identity()));
    }

    #[test]
    fn a_velocity_step_realises_the_twist_away_from_singularities() {
        let arm = rv3sb(Isometry3::identity(), Isometry3::identity());
        let mut q = [0.0, 0.3, 1.2, 0.2, 0.8, 0.1];
        let before = arm.tool_in_world(&q).translation.vector;
        let twist = Vector6::new(0.05, -0.02, 0.03, 0.0, 0.0, 0.0);
        let step = arm.velocity_step(&mut q, &twist, 0.001);
        let moved = (arm.tool_in_world(&q).translation.vector - before) / 0.001;
        assert_eq!(step.scale, 1.0);
        assert_eq!(step.damping, 0.0);
        assert!((moved - Vector3::new(0.05, -0.02, 0.03)).norm() < 1e-4, "{moved}");
    }

    /// A servo cycle keeps the least squares over its steps while each step
    /// resolves its own twist: they are made every 7 steps of 1 ms for the
    /// Melfa's 7.1 ms, every 2 for the PA-10's 2 ms; along a changing twist
    /// the tool's velocity is the commanded one to the Jacobian's change over
    /// a cycle (1.4e-3 of it over 7 ms, 2.4e-4 over 2 ms, against 1e-4 for an
    /// arm resolving every step, the steps' own first-order error); after
    /// 0.7 s the two arms' tools are 17 and 2 µm apart; joints set from
    /// outside within a cycle get least squares of their own; a cycle
    /// shorter than a step is every step, bit for bit.
    #[test]
    fn a_servo_cycle_resolves_each_twist_through_its_cycles_least_squares() {
        fn twist_at(k: usize) -> (Vector3<f64>, Vector6<f64>) {
            let t = k as f64 * 1e-3;
            let v = Vector3::new(0.05 * (3.0 * t).cos(), 0.04 * (2.0 * t).sin(), 0.03);
            (v, Vector6::new(v.x, v.y, v.z, 0.1 * t.sin(), 0.0, 0.05))
        }
        /// The joints after 700 steps, the worst relative error of the
        /// tool's velocity, and the steps at which the least squares were made.
        fn walk<const N: usize>(arm: &Arm<N>, cycle: f64, q0: [f64; N]) -> ([f64; N], f64, Vec<usize>) {
            let mut arm = arm.clone();
            arm.set_servo_cycle(cycle);
            let (mut q, mut worst, mut made) = (q0, 0.0_f64, Vec::new());
            for k in 0..700 {
                let (v, twist) = twist_at(k);
                let before = arm.tool_in_world(&q).translation.vector;
                arm.velocity_step(&mut q, &twist, 1e-3);
                let moved = (arm.tool_in_world(&q).translation.vector - before) / 1e-3;
                worst = worst.max((moved - v).norm() / v.norm());
                if arm.resolved.borrow().is_some_and(|r| r.since == 0.0) {
                    made.push(k);
                }
            }
            (q, worst, made)
        }
        fn check<const N: usize>(arm: &Arm<N>, cycle: f64, steps: usize, bound: f64, q0: [f64; N]) {
            let (every, every_error, _) = walk(arm, 0.0, q0);
            let (held, held_error, made) = walk(arm, cycle, q0);
            let (short, ..) = walk(arm, 0.5e-3, q0);
            assert_eq!(short.map(f64::to_bits), every.map(f64::to_bits), "a cycle shorter than a step");
            assert!(every_error < 2e-4, "every step: the tool's velocity off by {every_error}");
            assert!(held_error < bound, "held over {cycle} s: off by {held_error}");
            assert_eq!(made, (0..700).step_by(steps).collect::<Vec<_>>(), "made every {steps} steps");
            let (a, b) = (arm.tool_in_world(&held), arm.tool_in_world(&every));
            let apart = (a.translation.vector - b.translation.vector).norm();
            assert!(apart < 1e-4, "the tools ended {apart} m apart");

            // Joints set from outside one step into a cycle.
            let mut arm = arm.clone();
            arm.set_servo_cycle(cycle);
            let mut q = q0;
            arm.velocity_step(&mut q, &twist_at(0).1, 1e-3);
            let mut q = every;
            let (v, twist) = twist_at(1);
            let before = arm.tool_in_world(&q).translation.vector;
            arm.velocity_step(&mut q, &twist, 1e-3);
            assert_eq!(arm.resolved.borrow().map(|r| r.since), Some(0.0), "made anew for the new joints");
            let moved = (arm.tool_in_world(&q).translation.vector - before) / 1e-3;
            assert!((moved - v).norm() / v.norm() < 2e-4, "the jump's step realises its twist");
        }
        let q_melfa = [0.0, 0.3, 1.2, 0.2, 0.8, 0.1];
        check(&rv3sb(Isometry3::identity(), Isometry3::identity()), 0.0071, 7, 2e-3, q_melfa);
        let q_pa10 = [0.1, 0.4, 0.0, 1.2, 0.1, 0.8, 0.2];
        check(&pa10(Isometry3::identity(), Isometry3::identity()), 0.002, 2, 5e-4, q_pa10);
    }

    #[test]
    fn joint_speed_limits_scale_the_whole_step() {
        let arm = rv3sb(Isometry3::identity(), Isometry3::identity());
        let mut q = [0.0, 0.3, 1.2, 0.2, 0.8, 0.1];
        let q0 = q;
        let twist = Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let step = arm.velocity_step(&mut q, &twist, 0.001);
        assert!(step.scale < 1.0);
        for ((a, b), j) in q.iter().zip(&q0).zip(arm.joints()) {
            assert!((a - b).abs() / 0.001 <= j.max_speed * (1.0 + 1e-9));
        }
    }

    #[test]
    fn pushing_into_a_joint_limit_brakes_and_never_passes_it() {
        let arm = rv3sb(Isometry3::identity(), Isometry3::identity());
        let mut q = [0.0, 0.3, 1.2, 0.2, 0.8, 0.1];
        // Far outside the reach: the arm stretches until a limit or a
        // singularity stops it; no joint may leave its range and no step may jump.
        let twist = Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
        let mut last = q;
        for _ in 0..20_000 {
            arm.velocity_step(&mut q, &twist, 0.001);
            assert!(arm.within_limits(&q));
            for ((a, b), j) in q.iter().zip(&last).zip(arm.joints()) {
                assert!((a - b).abs() <= j.max_speed * 0.001 * (1.0 + 1e-9));
            }
            last = q;
        }
        let reach = arm.tool_in_world(&q).translation.vector.norm();
        assert!(reach > 0.6, "the arm did stretch ({reach} m)");
    }

    /// Regression (review of the speed work): a joint whose limits meet
    /// (min = max) made the redundant arm's null-space gain NaN. Such a
    /// joint stops the arm as a limit does (the step keeps its direction or
    /// moves nothing), reported as a limit, with every value finite.
    #[test]
    fn a_joint_fixed_by_its_limits_stops_the_arm_as_a_limit() {
        let mut arm = pa10(Isometry3::identity(), Isometry3::identity());
        let mut q = [0.0, 0.4, 0.3, 1.2, 0.0, 0.8, 0.0];
        let j = arm.joints()[2];
        arm.set_limits(2, q[2], q[2], j.max_speed);
        let before = q;
        let step = arm.velocity_step(&mut q, &Vector6::new(0.05, 0.0, 0.0, 0.0, 0.0, 0.0), 0.001);
        assert!(step.at_limit && step.scale == 0.0, "{step:?}");
        assert_eq!(q, before);
    }

    #[test]
    fn the_redundant_arm_moves_away_from_its_limits_without_moving_the_tool() {
        let arm = pa10(Isometry3::identity(), Isometry3::identity());
        let mut q = [0.0, 0.4, 2.6, 1.2, 0.0, 0.8, 0.0];
        let tool = arm.tool_in_world(&q);
        let mut last = tool.translation.vector;
        for _ in 0..2000 {
            arm.velocity_step(&mut q, &Vector6::zeros(), 0.001);
            let now = arm.tool_in_world(&q).translation.vector;
            assert!(
                (now - last).norm() <= 1e-6,
                "the null-space motion moved the tool {} m in a tick",
                (now - last).norm()
            );
            last = now;
        }
        assert!(q[2] < 2.58, "S3 moved towards the middle of its range: {}", q[2]);
        let now = arm.tool_in_world(&q);
        assert!((now.translation.vector - tool.translation.vector).norm() < 2e-3);
    }

    // --- the linear algebra by hand against nalgebra's, bit for bit ---

    /// [`Arm::velocity_step`] as it was before [`gram`] and [`Chol6`]:
    /// nalgebra's product, Cholesky factorisation and solve.
    fn velocity_step_nalgebra<const N: usize>(
        arm: &Arm<N>,
        q: &mut [f64; N],
        twist: &Vector6<f64>,
        dt: f64,
    ) -> VelocityStep {
        let jac = arm.jacobian(q);
        let jjt = jac * jac.transpose();
        let Some(plain) = (jjt + Matrix6::identity() * 1e-12).cholesky() else {
            return VelocityStep { scale: 0.0, min_singular_value: 0.0, damping: MAX_DAMPING, at_limit: false };
        };
        // Far from a singularity the estimate is refreshed every few steps
        // only (σ_min changes slowly as the arm moves); near one, every step.
        let (last_sigma, age) = arm.last_sigma.get();
        let sigma_min = if last_sigma > 2.0 * SINGULAR_REGION && age < SIGMA_REFRESH {
            arm.last_sigma.set((last_sigma, age + 1));
            last_sigma
        } else {
            let mut direction = arm.least_direction.get();
            let sigma = smallest_singular_value_nalgebra(&jjt, &plain, &mut direction, 2);
            arm.least_direction.set(direction);
            arm.last_sigma.set((sigma, 0));
            sigma
        };
        let damping = if sigma_min >= SINGULAR_REGION {
            0.0
        } else {
            MAX_DAMPING * (1.0 - (sigma_min / SINGULAR_REGION).powi(2)).sqrt()
        };
        let damped = if damping > 0.0 {
            (jjt + Matrix6::identity() * (damping * damping + 1e-12)).cholesky()
        } else {
            Some(plain)
        };
        let Some(chol) = damped else {
            return VelocityStep { scale: 0.0, min_singular_value: sigma_min, damping, at_limit: false };
        };
        let dq: SVector<f64, N> = if N > 6 {
            // Null-space motion towards the middle of each joint's range,
            // projected so it does not disturb the tool: J⁺ v + (I − J⁺J) q̇₀,
            // in one solve as q̇₀ + J⁺ (v − J q̇₀).
            let q0 = SVector::<f64, N>::from_fn(|i, _| arm.centring[i].1 * (q[i] - arm.centring[i].0));
            q0 + jac.tr_mul(&chol.solve(&(twist - jac * q0)))
        } else {
            jac.tr_mul(&chol.solve(twist))
        };
        if !dq.iter().all(|v| v.is_finite()) || !dt.is_finite() {
            // A non-finite twist (or step) moves nothing.
            return VelocityStep { scale: 0.0, min_singular_value: sigma_min, damping, at_limit: false };
        }
        let mut scale: f64 = 1.0;
        let mut at_limit = false;
        for (i, j) in arm.joints.iter().enumerate() {
            let v = dq[i];
            if v.abs() < 1e-15 {
                continue;
            }
            // Room left in the direction of motion.
            let room = if v > 0.0 { j.max - q[i] } else { q[i] - j.min }.max(0.0);
            let allowed = allowed_speed(j, room, dt);
            if allowed < j.max_speed {
                at_limit |= allowed < v.abs();
            }
            if allowed < v.abs() {
                scale = scale.min(allowed / v.abs());
            }
        }
        for (i, j) in arm.joints.iter().enumerate() {
            q[i] = (q[i] + dq[i] * scale * dt).clamp(j.min, j.max);
        }
        VelocityStep { scale, min_singular_value: sigma_min, damping, at_limit }
    }

    fn smallest_singular_value_nalgebra(
        jjt: &Matrix6<f64>,
        chol: &nalgebra::Cholesky<f64, nalgebra::Const<6>>,
        direction: &mut Vector6<f64>,
        iterations: usize,
    ) -> f64 {
        let mut rayleigh = f64::INFINITY;
        for _ in 0..iterations {
            let w = chol.solve(direction);
            let n = w.norm();
            if !n.is_finite() || n == 0.0 {
                *direction = Vector6::from_element(1.0 / 6.0_f64.sqrt());
                return 0.0;
            }
            *direction = w / n;
            rayleigh = direction.dot(&(jjt * *direction));
        }
        rayleigh.max(0.0).sqrt()
    }

    /// Random walks of twists (near singularities, into limits, stopping),
    /// on both DH arms and a chain: the joints after every step are
    /// nalgebra's path's bit for bit, and so is what the step reports.
    #[test]
    fn the_velocity_step_by_hand_is_nalgebras_bit_for_bit() {
        fn walk<const N: usize>(arm: &Arm<N>, rng: &mut Rng) {
            let (a, b) = (arm.clone(), arm.clone());
            let (mut damped, mut limited) = (0, 0);
            for start in 0..20 {
                let mut q = random_q(arm, rng, 0.0);
                if start % 3 == 0 {
                    q[N - 2] = 1e-4 * (rng.uniform() - 0.5); // a wrist singularity
                }
                let (mut qa, mut qb) = (q, q);
                for k in 0..400 {
                    let mut twist = Vector6::from_fn(|_, _| rng.uniform() - 0.5);
                    if k % 50 == 0 {
                        twist *= 0.0;
                    } else if k % 7 == 0 {
                        twist *= 20.0;
                    }
                    let dt = if k % 97 == 0 { 0.01 } else { 0.001 };
                    let sa = a.velocity_step(&mut qa, &twist, dt);
                    let sb = velocity_step_nalgebra(&b, &mut qb, &twist, dt);
                    let bits = |q: &[f64; N]| q.map(f64::to_bits);
                    assert_eq!(bits(&qa), bits(&qb), "start {start} step {k}");
                    assert_eq!(
                        [sa.scale, sa.min_singular_value, sa.damping].map(f64::to_bits),
                        [sb.scale, sb.min_singular_value, sb.damping].map(f64::to_bits)
                    );
                    assert_eq!(sa.at_limit, sb.at_limit);
                    damped += usize::from(sa.damping > 0.0);
                    limited += usize::from(sa.scale < 1.0);
                }
            }
            assert!(damped > 100 && limited > 100, "the walks reach singularities ({damped}) and limits ({limited})");
        }
        let mut rng = Rng::new(5);
        walk(&rv3sb(Isometry3::identity(), Isometry3::translation(0.0, 0.0, 0.1)), &mut rng);
        walk(&pa10(Isometry3::translation(-0.4, 0.0, 0.0), Isometry3::translation(0.0, 0.0, 0.2)), &mut rng);
        let pa = pa10(Isometry3::identity(), Isometry3::identity());
        let origins = std::array::from_fn(|i| pa.joints()[i].transform(0.0));
        let chain = Arm::from_chain(
            origins,
            *pa.joints(),
            Isometry3::translation(0.0, 0.0, 0.1),
            Isometry3::identity(),
            Isometry3::identity(),
        );
        walk(&chain, &mut rng);
    }

    /// A frame turned about x only (URDF origins of roll only, the identity,
    /// a tool turned half a turn about x) follows another by the product
    /// without its zeros: the general product's value, entry for entry.
    #[test]
    fn the_product_with_a_turn_about_x_is_the_general_one_bit_for_bit() {
        let mut rng = Rng::new(21);
        let mut u = || 4.0 * (rng.uniform() - 0.5);
        for k in 0..2000 {
            let t = Frame::from_isometry(&Isometry3::new(Vector3::new(u(), u(), u()), Vector3::new(u(), u(), u())));
            let roll = match k % 4 {
                0 => 0.0,
                1 => std::f64::consts::FRAC_PI_2 * if k % 8 == 1 { 1.0 } else { -1.0 },
                2 => std::f64::consts::PI,
                _ => u(),
            };
            let rotation = UnitQuaternion::from_euler_angles(roll, 0.0, 0.0);
            let next = Fixed::new(&Isometry3::from_parts(Translation3::new(u(), 0.0, u()), rotation));
            assert!(next.about_x, "roll {roll}");
            let (fast, general) = (next.after(&t), t.then(&next.frame));
            assert!(fast.r == general.r && fast.p == general.p, "roll {roll}: {fast:?} vs {general:?}");
        }
        let turned = Fixed::new(&Isometry3::rotation(Vector3::new(0.0, 0.3, 0.0)));
        assert!(!turned.about_x, "a turn about y is not");
    }
}
