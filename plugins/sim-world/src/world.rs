//! The world: rigid objects, box obstacles (the table among them), gravity,
//! and what a hand's fingers do to an object.
//!
//! Analytic and deterministic (DESIGN.md, "Simulation"): no physics engine.
//! Objects keep their orientation (no tipping); they rest on the highest
//! obstacle top below them (or a floor 1 m below the world origin), fall
//! under gravity when nothing holds them, and follow a hand while the
//! contacts' Coulomb friction capacity covers the load.

pub use eima_world::{NOMINAL_KINETIC_FRICTION, NOMINAL_STATIC_FRICTION, ObjectSpec, ObstacleSpec, Shape, WorldSpec};
use std::cell::Cell;

use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::rng::Rng;

/// Gravity, m/s².
pub const GRAVITY: f64 = 9.81;
/// The boxes of a body [`World::contact_wrench`] converts once per call
/// (a hand's palm and fingers); any more are converted per test.
const MAX_CONTACT_BOXES: usize = 8;
/// Where objects stop falling when no obstacle is below them, world z, m.
pub const FLOOR_Z: f64 = -1.0;

fn rotation(q: [f64; 4]) -> UnitQuaternion<f64> {
    let [x, y, z, w] = q;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

fn pose(p: [f64; 3], q: [f64; 4]) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), rotation(q))
}

/// An oriented box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obb {
    /// Its centre and orientation, world frame.
    pub pose: Isometry3<f64>,
    /// Half its size along its own axes, m.
    pub half: Vector3<f64>,
}

impl Obb {
    /// How deep a world point lies inside the box and the outward normal of
    /// the nearest face (world frame); `None` if it is outside.
    pub fn penetration(&self, point: &Point3<f64>) -> Option<(f64, Vector3<f64>)> {
        Solid::oriented(self).penetration(point)
    }

    /// How far `other` overlaps this box and the direction (world, unit)
    /// that pushes it out along the least overlap, over the six face axes of
    /// both boxes; `None` if they are apart.
    pub fn overlap(&self, other: &Obb) -> Option<(f64, Vector3<f64>)> {
        Solid::of(self).overlap(&Solid::of(other))
    }

    /// The eight corners, world frame.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let mut out = [Point3::origin(); 8];
        for (i, c) in out.iter_mut().enumerate() {
            let s = |bit: usize| if i & (1 << bit) == 0 { -1.0 } else { 1.0 };
            let local = Point3::new(s(0) * self.half.x, s(1) * self.half.y, s(2) * self.half.z);
            *c = self.pose * local;
        }
        out
    }

    /// The half extent of the box along a world direction `d` (unit).
    pub fn support(&self, d: &Vector3<f64>) -> f64 {
        Solid::oriented(self).support(d)
    }
}

/// An [`Obb`] in the form the contact tests want: its axes as the columns
/// of a rotation matrix (a quaternion rotation per test costs several times
/// a matrix product) and its bounding sphere's radius, both computed once
/// per box, not once per pair or point tested.
#[derive(Debug, Clone, Copy)]
struct Solid {
    center: Vector3<f64>,
    axes: Matrix3<f64>,
    half: Vector3<f64>,
    radius: f64,
}

impl Solid {
    /// The box with its bounding sphere (for [`overlap`](Self::overlap)).
    fn of(b: &Obb) -> Self {
        Solid { radius: b.half.norm(), ..Self::oriented(b) }
    }

    /// The box without its bounding sphere's square root (an infinite
    /// radius: the broad phase then never rejects, so any test stays right),
    /// for a single support or penetration.
    fn oriented(b: &Obb) -> Self {
        Solid {
            center: b.pose.translation.vector,
            axes: *b.pose.rotation.to_rotation_matrix().matrix(),
            half: b.half,
            radius: f64::INFINITY,
        }
    }

    fn support(&self, d: &Vector3<f64>) -> f64 {
        self.axes.tr_mul(d).abs().dot(&self.half)
    }

    fn penetration(&self, point: &Point3<f64>) -> Option<(f64, Vector3<f64>)> {
        let local = self.axes.tr_mul(&(point.coords - self.center));
        let mut best = (f64::INFINITY, 0);
        for i in 0..3 {
            let depth = self.half[i] - local[i].abs();
            if depth <= 0.0 {
                return None;
            }
            if depth < best.0 {
                best = (depth, i);
            }
        }
        let (depth, i) = best;
        Some((depth, self.axes.column(i) * local[i].signum()))
    }

    /// Whether the sphere (`centre`, `radius`) may overlap this box: false
    /// when it misses this box's bounding sphere or one of its slabs — the
    /// broad phase of [`overlap`](Self::overlap), for a sphere around many
    /// boxes at once.
    fn may_touch_sphere(&self, centre: &Vector3<f64>, radius: f64) -> bool {
        let d = centre - self.center;
        if d.norm_squared() > (self.radius + radius).powi(2) {
            return false;
        }
        let local = self.axes.tr_mul(&d);
        !(0..3).any(|i| local[i].abs() > self.half[i] + radius)
    }

    fn overlap(&self, other: &Solid) -> Option<(f64, Vector3<f64>)> {
        // Broad phase: the bounding spheres, then the other's sphere against
        // this box's slabs.
        if !self.may_touch_sphere(&other.center, other.radius) {
            return None;
        }
        let d = other.center - self.center;
        let mut best = (f64::INFINITY, Vector3::zeros());
        for owner in [self, other] {
            for k in 0..3 {
                let axis: Vector3<f64> = owner.axes.column(k).into();
                let along = d.dot(&axis);
                let depth = self.support(&axis) + other.support(&axis) - along.abs();
                if depth <= 0.0 {
                    return None;
                }
                if depth < best.0 {
                    best = (depth, if along >= 0.0 { axis } else { -axis });
                }
            }
        }
        Some(best)
    }
}

/// An obstacle in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Its name.
    pub name: String,
    /// Its box.
    pub bounds: Obb,
}

/// What an object is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// On a support, at rest.
    Resting,
    /// Squeezed between fingers; `offset` is its pose in the grasp frame,
    /// `sliding` whether the contacts are slipping.
    Gripped {
        /// The object's pose in the grasp frame where the pads stuck to it
        /// (compliant pads let it sit off that pose by their shear).
        offset: Isometry3<f64>,
        /// Whether the contacts slip (kinetic friction).
        sliding: bool,
    },
    /// In free fall.
    Falling,
}

/// One rigid object.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Its name.
    pub name: String,
    /// Its shape.
    pub shape: Shape,
    /// Its size, m.
    pub size: [f64; 3],
    /// Its mass, kg.
    pub mass: f64,
    /// Static friction against the pads.
    pub static_friction: f64,
    /// Kinetic friction against the pads.
    pub kinetic_friction: f64,
    /// Its pose, world frame.
    pub pose: Isometry3<f64>,
    /// Its linear velocity, world frame, m/s.
    pub velocity: Vector3<f64>,
    /// What it is doing.
    pub phase: Phase,
    /// Its surface texture: (relative amplitude, wavelength m, phase rad) of
    /// two stiffness ripples along its height. A real surface is never
    /// perfectly even, and it is by such features that a tactile array sees
    /// an object slide.
    pub texture: [(f64, f64, f64); 2],
    /// [`Object::texture_rows`]' rotation per step of each ripple, and the
    /// step and wavelengths it is for.
    texture_steps: TextureSteps,
}

/// A cache of the step rotations of [`Object::texture_rows`] (the pads'
/// pitch is the step, call after call): ((step, wavelengths), (sin, cos) per
/// ripple). Any two are equal (a cache does not make objects differ).
#[derive(Debug, Clone, Default)]
struct TextureSteps(Cell<Option<TextureStep>>);

/// [`TextureSteps`]' entry: what it was computed for (the step and the
/// ripples' wavelengths), and each ripple's (sin, cos) of one step.
type TextureStep = ((f64, [f64; 2]), [(f64, f64); 2]);

impl PartialEq for TextureSteps {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Object {
    /// Half the object's extent along a world direction `d` (unit).
    pub fn support(&self, d: &Vector3<f64>) -> f64 {
        match self.shape {
            Shape::Box => self.bounds().support(d),
            Shape::Cylinder => {
                let axis = self.pose.rotation * Vector3::z();
                let along = axis.dot(d).abs();
                0.5 * self.size[0] * (1.0 - along * along).max(0.0).sqrt() + 0.5 * self.size[2] * along
            }
        }
    }

    /// Its bounding box.
    pub fn bounds(&self) -> Obb {
        Obb { pose: self.pose, half: Vector3::new(self.size[0], self.size[1], self.size[2]) * 0.5 }
    }

    /// The world z of its lowest point.
    pub fn bottom(&self) -> f64 {
        self.pose.translation.z - self.support(&Vector3::z())
    }

    /// The relative pad-pressure factor at height `s` (m) along its surface.
    pub fn texture_at(&self, s: f64) -> f64 {
        1.0 + self.texture.iter().map(|(a, l, p)| a * (std::f64::consts::TAU * s / l + p).sin()).sum::<f64>()
    }

    /// [`Object::texture_at`] at `s0`, `s0 + step`, `s0 + 2·step`, … into
    /// `out`: a pad's rows, one sine and cosine per ripple and call (each
    /// next value by the angle-addition rotation) instead of one per row.
    pub fn texture_rows(&self, s0: f64, step: f64, out: &mut [f64]) {
        out.fill(1.0);
        let key = (step, self.texture.map(|(_, l, _)| l));
        let steps = match self.texture_steps.0.get() {
            Some((at, steps)) if at == key => steps,
            _ => {
                let steps = self.texture.map(|(_, l, _)| (std::f64::consts::TAU * step / l).sin_cos());
                self.texture_steps.0.set(Some((key, steps)));
                steps
            }
        };
        for ((a, l, p), (sd, cd)) in self.texture.iter().zip(steps) {
            let (mut sin, mut cos) = (std::f64::consts::TAU * s0 / l + p).sin_cos();
            for t in out.iter_mut() {
                *t += a * sin;
                (sin, cos) = (sin * cd + cos * sd, cos * cd - sin * sd);
            }
        }
    }
}

/// The simulated world.
#[derive(Debug, Clone)]
pub struct World {
    /// The objects.
    pub objects: Vec<Object>,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Whether sensors add noise.
    pub noise: bool,
    rng: Rng,
}

impl World {
    /// The world a sim driver is given (`DriverSetup::world`), checked: an
    /// error names the first problem's field.
    pub fn from_spec(spec: &WorldSpec) -> Result<Self, String> {
        if let Some((path, problem)) = spec.problems().into_iter().next() {
            return Err(format!("the world cannot be simulated: {path} {problem}"));
        }
        Ok(Self::new(spec))
    }

    /// Builds the world and lets every object settle onto its support.
    pub fn new(spec: &WorldSpec) -> Self {
        let mut rng = Rng::new(spec.seed);
        let obstacles = spec
            .obstacles
            .iter()
            .map(|o| Obstacle {
                name: o.name.to_string(),
                bounds: Obb { pose: pose(o.position, o.orientation), half: Vector3::from(o.size) * 0.5 },
            })
            .collect();
        let mut texture_rng = rng.fork();
        let objects = spec
            .objects
            .iter()
            .map(|o| {
                let mut ripple = |l: f64| (0.15, l * (0.8 + 0.4 * texture_rng.uniform()), texture_rng.uniform() * 6.3);
                Object {
                    name: o.name.to_string(),
                    shape: o.shape,
                    size: o.size,
                    mass: o.mass,
                    static_friction: o.static_friction,
                    kinetic_friction: o.kinetic_friction,
                    pose: pose(o.position, o.orientation),
                    velocity: Vector3::zeros(),
                    phase: Phase::Resting,
                    texture: [ripple(0.018), ripple(0.007)],
                    texture_steps: TextureSteps::default(),
                }
            })
            .collect();
        let mut world = Self { objects, obstacles, noise: spec.noise, rng };
        for i in 0..world.objects.len() {
            let top = world.support_top(i);
            let o = &mut world.objects[i];
            let lift = top - o.bottom();
            o.pose.translation.z += lift;
        }
        world
    }

    /// A noise source for one device, derived from the world's seed.
    pub fn noise_source(&mut self) -> Rng {
        self.rng.fork()
    }

    /// The highest obstacle top under object `i`'s centre (or the floor).
    pub fn support_top(&self, i: usize) -> f64 {
        let o = &self.objects[i];
        let c = o.pose.translation.vector;
        let bottom = o.bottom();
        self.obstacles
            .iter()
            .filter_map(|ob| {
                let local = ob.bounds.pose.inverse_transform_point(&Point3::from(c));
                let inside = local.x.abs() <= ob.bounds.half.x && local.y.abs() <= ob.bounds.half.y;
                let top = ob.bounds.pose.translation.z + ob.bounds.support(&Vector3::z());
                (inside && top <= bottom + 0.02).then_some(top)
            })
            .fold(FLOOR_Z, f64::max)
    }

    /// Moves every object that nothing holds (falling ones fall, and land).
    /// A resting object is left alone: whoever lifts one off its support
    /// marks it [`Phase::Falling`].
    pub fn step_free(&mut self, dt: f64, skip: Option<usize>) {
        for i in 0..self.objects.len() {
            if Some(i) == skip {
                continue;
            }
            // A resting object stays where it is (nothing here moves it).
            if self.objects[i].phase == Phase::Resting {
                continue;
            }
            let top = self.support_top(i);
            let o = &mut self.objects[i];
            if matches!(o.phase, Phase::Gripped { .. }) {
                o.phase = Phase::Falling;
            }
            if o.bottom() > top + 1e-6 {
                o.phase = Phase::Falling;
            }
            if o.phase == Phase::Falling {
                o.velocity.z -= GRAVITY * dt;
                o.pose.translation.vector += o.velocity * dt;
                let b = o.bottom();
                if b <= top {
                    o.pose.translation.z += top - b;
                    o.velocity = Vector3::zeros();
                    o.phase = Phase::Resting;
                }
            } else {
                o.velocity = Vector3::zeros();
            }
        }
    }
}

impl World {
    /// The force (and its torque about `about`) the obstacles and the
    /// objects other than `skip` exert on a body made of `boxes` and
    /// `points`: a stiff penalty, `stiffness` N/m times the penetration
    /// depth. A box is pushed out along its minimum-translation direction
    /// (the least-overlapping of the two boxes' face axes), from its deepest
    /// point; a point out of the nearest face. This is the contact a
    /// current-residual or force/torque sensor sees; the kinematic arm itself
    /// is not stopped by it (a hand driven deep into a box reads the face it
    /// is nearest to, not the one it came through).
    pub fn contact_wrench(
        &self,
        boxes: &[Obb],
        points: &[Point3<f64>],
        skip: Option<usize>,
        stiffness: f64,
        about: &Point3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let mut force = Vector3::zeros();
        let mut torque = Vector3::zeros();
        let world = self
            .obstacles
            .iter()
            .map(|o| o.bounds)
            .chain(self.objects.iter().enumerate().filter(|(i, _)| Some(*i) != skip).map(|(_, o)| o.bounds()));
        // All the boxes in one bounding sphere: a world body it misses (by
        // more than a nanometre, against rounding) misses every box's own
        // bounding sphere and slabs, so its pairs are not tested one by one
        // (their overlap would be `None`: the sum is the same, bit for bit).
        let group = boxes.first().map(|b0| {
            let c = b0.pose.translation.vector;
            let r = boxes.iter().map(|b| (b.pose.translation.vector - c).norm() + b.half.norm()).fold(0.0, f64::max);
            (c, r + 1e-9)
        });
        // Each box's matrix form once, not once per pair, and only once a
        // world body comes near them.
        let mut solids: Option<[Option<Solid>; MAX_CONTACT_BOXES]> = None;
        let extra = boxes.len().saturating_sub(MAX_CONTACT_BOXES);
        for w in world {
            let w = Solid::of(&w);
            if let Some((c, r)) = group
                && !w.may_touch_sphere(&c, r)
            {
                // Only the points can touch it.
            } else {
                let solids = solids.get_or_insert_with(|| {
                    let mut s = [None; MAX_CONTACT_BOXES];
                    for (s, b) in s.iter_mut().zip(boxes) {
                        *s = Some(Solid::of(b));
                    }
                    s
                });
                let mut push = |b: &Solid| {
                    if let Some((depth, normal)) = w.overlap(b) {
                        let f = normal * (stiffness * depth);
                        let deepest = b.center - normal * b.support(&normal);
                        force += f;
                        torque += (deepest - about.coords).cross(&f);
                    }
                };
                solids.iter().flatten().for_each(&mut push);
                // (More boxes than the array holds: converted as they come.)
                boxes[boxes.len() - extra..].iter().for_each(|b| push(&Solid::of(b)));
            }
            for p in points {
                if let Some((depth, normal)) = w.penetration(p) {
                    let f = normal * (stiffness * depth);
                    force += f;
                    torque += (p - about).cross(&f);
                }
            }
        }
        (force, torque)
    }
}

/// A hand's velocity and acceleration by differences of its positions over
/// the steps, for what it holds to follow. Steps may differ in length (a
/// gripper stepped at its pads' 230 Hz frames takes steps of 4 and 5 ms at
/// 1 kHz): each velocity is the mean over its step, so the acceleration is
/// their difference over the time between the steps' middles (for steps of
/// one length, bit for bit the difference over the step). Taken over the
/// later step alone, steps of 4 and 5 ms misread an accelerating lift by
/// up to 12 %, and slipped a borderline grasp.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct HandMotion {
    last: Option<(Vector3<f64>, Vector3<f64>, f64)>,
}

impl HandMotion {
    /// The velocity and acceleration of a step of `dt` that ends at `position`
    /// (zero at the first step).
    pub(crate) fn step(&mut self, position: Vector3<f64>, dt: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (velocity, acceleration) = match self.last {
            None => (Vector3::zeros(), Vector3::zeros()),
            Some((p, v, last_dt)) => {
                let velocity = (position - p) / dt;
                (velocity, (velocity - v) / (0.5 * (dt + last_dt)))
            }
        };
        self.last = Some((position, velocity, dt));
        (velocity, acceleration)
    }
}

#[cfg(test)]
mod tests {

    /// Steps of one length: the plain differences, bit for bit; steps of
    /// 4 and 5 ms along p = ½ a t²: the acceleration a, to rounding.
    #[test]
    fn a_hands_motion_is_differences_over_the_steps_middles() {
        let mut m = HandMotion::default();
        let p = |t: f64| Vector3::new(0.5 * 2.0 * t * t, 0.1 * t, 0.0);
        assert_eq!(m.step(p(0.0), 1e-3), (Vector3::zeros(), Vector3::zeros()), "the first step");
        let (v1, _) = m.step(p(1e-3), 1e-3);
        let (v2, a2) = m.step(p(2e-3), 1e-3);
        assert_eq!(v2, (p(2e-3) - p(1e-3)) / 1e-3);
        assert_eq!(a2, (v2 - v1) / 1e-3);

        let mut m = HandMotion::default();
        let mut t = 0.0;
        m.step(p(t), 4e-3);
        for k in 0..20 {
            let dt = if k % 3 == 0 { 5e-3 } else { 4e-3 };
            t += dt;
            let (_, a) = m.step(p(t), dt);
            if k > 0 {
                assert!((a - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-9, "step {k}: {a}");
            }
        }
    }

    use super::*;

    fn spec() -> WorldSpec {
        serde_json::from_str(
            r#"{"seed":3,"objects":[{"name":"salt","shape":"box","position":[0.4,0.1,0.5],
                "size":[0.05,0.05,0.12],"mass":0.5}],
               "obstacles":[{"name":"table","position":[0.45,0,-0.01],"size":[0.8,1.2,0.02]}]}"#,
        )
        .unwrap()
    }

    /// The box tests as they were before the matrix form (commit ef3c780,
    /// which called it bit for bit; commit ca5f813 corrected that to
    /// rounding): a quaternion rotation per axis and point.
    mod quaternion_form {
        use nalgebra::{Point3, Vector3};

        use super::Obb;

        pub fn support(b: &Obb, d: &Vector3<f64>) -> f64 {
            let local = b.pose.rotation.inverse() * d;
            (0..3).map(|i| local[i].abs() * b.half[i]).sum()
        }

        pub fn penetration(b: &Obb, point: &Point3<f64>) -> Option<(f64, Vector3<f64>)> {
            let local = b.pose.inverse_transform_point(point);
            let mut best = (f64::INFINITY, Vector3::zeros());
            for i in 0..3 {
                let depth = b.half[i] - local[i].abs();
                if depth <= 0.0 {
                    return None;
                }
                if depth < best.0 {
                    let mut n = Vector3::zeros();
                    n[i] = local[i].signum();
                    best = (depth, b.pose.rotation * n);
                }
            }
            Some(best)
        }

        pub fn overlap(a: &Obb, other: &Obb) -> Option<(f64, Vector3<f64>)> {
            let d = other.pose.translation.vector - a.pose.translation.vector;
            // Broad phase: the bounding spheres, then the other's sphere
            // against this box's slabs (the face axes alone would call some
            // boxes apart along an edge-edge axis overlapping).
            let reach = other.half.norm();
            if d.norm_squared() > (a.half.norm() + reach).powi(2) {
                return None;
            }
            let local = a.pose.rotation.inverse() * d;
            if (0..3).any(|i| local[i].abs() > a.half[i] + reach) {
                return None;
            }
            let mut best = (f64::INFINITY, Vector3::zeros());
            for (owner, k) in [(a, 0), (a, 1), (a, 2), (other, 0), (other, 1), (other, 2)] {
                let axis = owner.pose.rotation * Vector3::ith(k, 1.0);
                let depth = support(a, &axis) + support(other, &axis) - d.dot(&axis).abs();
                if depth <= 0.0 {
                    return None;
                }
                if depth < best.0 {
                    best = (depth, if d.dot(&axis) >= 0.0 { axis } else { -axis });
                }
            }
            Some(best)
        }
    }

    /// The boxes' matrix form against the quaternion form, over random
    /// boxes, directions and points: the same answers to 1e-15 m and 1e-14
    /// in the normals (equal to rounding), the same contact or none except
    /// where the quaternion form's depth is within 1e-15 m of zero.
    #[test]
    fn the_box_tests_are_the_quaternion_ones_to_rounding() {
        let mut rng = Rng::new(59);
        let random_box = |rng: &mut Rng, spread: f64| Obb {
            pose: Isometry3::new(
                Vector3::from_fn(|_, _| spread * (rng.uniform() - 0.5)),
                Vector3::from_fn(|_, _| 6.0 * (rng.uniform() - 0.5)),
            ),
            half: Vector3::from_fn(|_, _| 0.005 + 0.1 * rng.uniform()),
        };
        let same = |a: Option<(f64, Vector3<f64>)>, b: Option<(f64, Vector3<f64>)>, what: &str| match (a, b) {
            (Some((da, na)), Some((db, nb))) => {
                assert!((da - db).abs() <= 1e-15 && (na - nb).amax() <= 1e-14, "{what}: {da} {na} vs {db} {nb}")
            }
            (None, None) => {}
            (a, b) => {
                let depth = a.or(b).unwrap().0;
                assert!(depth <= 1e-15, "{what}: {a:?} vs {b:?}");
            }
        };
        let (mut contacts, mut points_inside) = (0, 0);
        for _ in 0..20_000 {
            let (a, b) = (random_box(&mut rng, 0.3), random_box(&mut rng, 0.3));
            let d = Vector3::from_fn(|_, _| rng.uniform() - 0.5).normalize();
            assert!((a.support(&d) - quaternion_form::support(&a, &d)).abs() <= 1e-15);
            let fast = a.overlap(&b);
            same(fast, quaternion_form::overlap(&a, &b), "overlap");
            contacts += usize::from(fast.is_some());
            let p = Point3::from(a.pose.translation.vector + Vector3::from_fn(|_, _| 0.15 * (rng.uniform() - 0.5)));
            let inside = a.penetration(&p);
            same(inside, quaternion_form::penetration(&a, &p), "penetration");
            points_inside += usize::from(inside.is_some());
        }
        assert!(contacts > 2000 && points_inside > 2000, "{contacts} overlaps, {points_inside} points inside");
    }

    #[test]
    fn texture_rows_are_the_texture_at_each_row() {
        let w = World::new(&spec());
        let o = &w.objects[0];
        let mut rows = [0.0; 14];
        o.texture_rows(-0.0221, 0.0034, &mut rows);
        for (k, t) in rows.iter().enumerate() {
            let exact = o.texture_at(-0.0221 + k as f64 * 0.0034);
            assert!((t - exact).abs() < 1e-13, "row {k}: {t} vs {exact}");
        }
        assert!(rows.iter().any(|t| (t - 1.0).abs() > 0.01), "a textured surface");
    }

    /// Texture rows by angle addition (commit 764511f) against the texture
    /// at each row, over random ripples, starts, pitches and row counts (up
    /// to 64 rows, a pad has 13 or 14): equal to 1e-13 (rounding, growing
    /// with the row).
    #[test]
    fn texture_rows_are_the_texture_at_each_row_for_random_ripples() {
        let mut o = World::new(&spec()).objects[0].clone();
        let mut rng = Rng::new(79);
        let mut rows = [0.0; 64];
        let mut worst: f64 = 0.0;
        for _ in 0..5000 {
            o.texture = [0, 1].map(|_| (0.3 * rng.uniform(), 0.003 + 0.03 * rng.uniform(), 6.3 * rng.uniform()));
            let (s0, pitch) = (0.2 * (rng.uniform() - 0.5), 0.001 + 0.005 * rng.uniform());
            let n = 1 + (rng.next_u64() % 64) as usize;
            o.texture_rows(s0, pitch, &mut rows[..n]);
            for (k, t) in rows[..n].iter().enumerate() {
                worst = worst.max((t - o.texture_at(s0 + k as f64 * pitch)).abs());
            }
        }
        assert!(worst <= 1e-13, "{worst:e}");
    }

    #[test]
    fn objects_settle_onto_the_table_and_a_dropped_one_lands() {
        let mut w = World::new(&spec());
        assert!(w.objects[0].bottom().abs() < 1e-12, "settled at start");
        w.objects[0].pose.translation.z += 0.1;
        w.objects[0].phase = Phase::Falling;
        for _ in 0..1000 {
            w.step_free(0.001, None);
        }
        assert_eq!(w.objects[0].phase, Phase::Resting);
        assert!(w.objects[0].bottom().abs() < 1e-12);
    }

    #[test]
    fn bad_worlds_are_refused_with_the_field_named() {
        let bad = r#"{"objects":[{"name":"jar","position":[0,0,0],"size":[0.1,0.1,0.1],"mass":0.5,
                       "static_friction":0.3,"kinetic_friction":0.5}]}"#;
        let e = World::from_spec(&serde_json::from_str(bad).unwrap()).unwrap_err();
        assert!(e.contains("objects[0].kinetic_friction"), "{e}");
        assert!(serde_json::from_str::<WorldSpec>(r#"{"objects":[],"gravity":1}"#).is_err());
    }

    /// A body of more boxes than are converted once per call feels the sum
    /// of what each box alone feels.
    #[test]
    fn a_wrench_on_many_boxes_is_the_sum_over_the_boxes() {
        let w = World::new(&spec());
        let boxes: Vec<Obb> = (0..MAX_CONTACT_BOXES + 3)
            .map(|k| Obb {
                pose: Isometry3::translation(0.3 + 0.02 * k as f64, 0.01 * k as f64, -0.004 * k as f64),
                half: Vector3::new(0.01, 0.01, 0.01),
            })
            .collect();
        let about = Point3::new(0.3, 0.0, 0.1);
        let (force, torque) = w.contact_wrench(&boxes, &[], None, 5000.0, &about);
        let (mut f, mut t) = (Vector3::zeros(), Vector3::zeros());
        for b in &boxes {
            let (bf, bt) = w.contact_wrench(std::slice::from_ref(b), &[], None, 5000.0, &about);
            (f, t) = (f + bf, t + bt);
        }
        assert!(f.norm() > 1.0, "the boxes are in the table: {f}");
        assert!((force - f).norm() < 1e-9 && (torque - t).norm() < 1e-9, "{force} {torque} vs {f} {t}");
        assert_eq!(w.contact_wrench(&[], &[], None, 5000.0, &about), (Vector3::zeros(), Vector3::zeros()));
    }

    #[test]
    fn a_box_pressed_into_the_table_feels_a_force_upwards() {
        let w = World::new(&spec());
        let finger = Obb { pose: Isometry3::translation(0.3, 0.0, 0.004), half: Vector3::new(0.01, 0.005, 0.005) };
        let (f, _) = w.contact_wrench(&[finger], &[], None, 5000.0, &Point3::origin());
        assert!(f.z > 0.0 && f.x.abs() < 1e-12, "{f}");
        let above = Obb { pose: Isometry3::translation(0.3, 0.0, 0.1), ..finger };
        let (f, _) = w.contact_wrench(&[above], &[], None, 5000.0, &Point3::origin());
        assert_eq!(f, Vector3::zeros());
        // Two fingers straddling the salt box's top, 2 mm into it: both are
        // pushed up, the forces add (they do not cancel sideways).
        let o = w.objects[0].pose.translation.vector;
        let top = w.objects[0].bounds().pose.translation.z + 0.06;
        let left = Obb {
            pose: Isometry3::translation(o.x, o.y + 0.02, top + 0.005 - 0.002),
            half: Vector3::new(0.01, 0.005, 0.005),
        };
        let right = Obb { pose: Isometry3::translation(o.x, o.y - 0.02, top + 0.005 - 0.002), ..left };
        let (f, _) = w.contact_wrench(&[left, right], &[], None, 5000.0, &Point3::origin());
        assert!((f - Vector3::new(0.0, 0.0, 2.0 * 5000.0 * 0.002)).norm() < 1e-9, "{f}");
    }
}
