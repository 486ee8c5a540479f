//! Two opposing finger pads on an object: a parallel-jaw grip with Coulomb
//! stick and slip (PLATFORMS.md, "Contact models").
//!
//! The grasp frame G is the tool centre point: the pads face each other
//! across G's y axis at y = ±opening/2, each pad spans `width` along G's x
//! and `height` along G's z, centred on G. The approach direction is −z of G.
//!
//! Per step:
//! 1. the fingers move towards their target opening at their speed; an
//!    object between the pads stops them at its width, where the pads are
//!    squeezed (stiffness `stiffness`) until the force reaches the motor's
//!    force limit (a current-controlled gripper);
//! 2. closing on an object that rests on a support pushes it to the middle;
//! 3. squeezed, the object follows the hand while the two soft contacts hold
//!    the load, (T / 2μF)² + (M / 2eμF)² ≤ 1 with T the tangential load
//!    m·(a + g) less what the support carries, M the torque about the grip
//!    axis and e = ⅔·a for the patch's radius a; beyond it the pads slide
//!    along the object under kinetic friction (the object stays behind on
//!    its support, or drops through the fingers), re-checked every step
//!    with μ_k until it sticks again. Pads with a shear stiffness
//!    ([`PadGeometry::shear_stiffness`]) hold a stuck object by that spring:
//!    it hangs below its grasped pose by load/2k, and a lift loads the pads
//!    gradually while the support still carries the rest, so a grip too weak
//!    for the object first reaches 2μ_sF, then drops to 2μ_kF as it slips
//!    (the static peak a wrench sensor sees); rigid pads (`None`) take the
//!    whole load in one step;
//! 4. once the object's extent leaves the pads, or the fingers open, it is
//!    free: it falls and lands.
//!
//! The object does not rotate in the grip (a torque beyond the limit makes
//! it slide, not swing); the arm is kinematic, so a contact does not stop
//! it (the wrench estimate reports it instead).

use nalgebra::{Isometry3, Point3, Vector3};

use crate::world::{GRAVITY, HandMotion, Phase, Shape, World};

/// The pads' geometry and compliance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadGeometry {
    /// Pad extent along the grasp frame's x, m.
    pub width: f64,
    /// Pad extent along the grasp frame's z, m.
    pub height: f64,
    /// Squeeze stiffness: grip force per metre the opening closes past the
    /// object's width, N/m.
    pub stiffness: f64,
    /// Shear stiffness of each pad with the finger behind it: tangential
    /// force per metre the object moves against its stuck position, N/m.
    /// `None` holds a stuck object rigidly. With a shear stiffness, lifting
    /// an object off its support loads the pads gradually, so a grip too
    /// weak for it first carries the static limit 2μ_sF and then drops to
    /// the kinetic 2μ_kF as it slips: the peak a wrench sensor can see.
    pub shear_stiffness: Option<f64>,
}

/// The contact patch both pads share (mirror images of each other).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripContact {
    /// Normal force on each pad, N.
    pub normal_force: f64,
    /// Patch centre on the pad, grasp-frame x and z, m.
    pub center: [f64; 2],
    /// Patch half extents along x and z, m.
    pub half_extent: [f64; 2],
    /// The object touched.
    pub object: usize,
    /// Where the object's centre lies along the grasp frame's z, m (so a
    /// pad model can tell which part of the object's surface each cell sees).
    pub object_z: f64,
    /// Whether the contacts slip.
    pub sliding: bool,
}

/// What one grip step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripStep {
    /// The finger opening, m.
    pub opening: f64,
    /// The contact, if both pads touch an object.
    pub contact: Option<GripContact>,
    /// The force the object exerts on the hand, world frame, N.
    pub load: Vector3<f64>,
}

/// A parallel-jaw grip in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct ParallelGrip {
    /// The pads.
    pub pad: PadGeometry,
    /// The largest opening, m.
    pub max_opening: f64,
    /// The jaws' largest acceleration, m/s².
    pub max_acceleration: f64,
    opening: f64,
    jaw_velocity: f64,
    motion: HandMotion,
    /// The pads' width and height and their diagonal (the broad phase's
    /// reach), computed once for them, not every step.
    pad_diagonal: (f64, f64, f64),
}

/// How a stuck object is held ([`ParallelGrip::hold`]): where, the pads'
/// tangential force on it, what the hand carries, the torque about the
/// squeeze axis, and whether its support still holds it up.
struct Hold {
    held_at: Vector3<f64>,
    pad_force: Vector3<f64>,
    carried: Vector3<f64>,
    torque: f64,
    supported: bool,
}

/// An object's extent in the grasp frame: its centre and half extents along x, y, z.
struct Extent {
    center: Vector3<f64>,
    half: Vector3<f64>,
}

fn extent(world: &World, i: usize, grasp: &Isometry3<f64>) -> Extent {
    let o = &world.objects[i];
    let center = grasp.inverse_transform_point(&Point3::from(o.pose.translation.vector)).coords;
    let axis = |k: usize| grasp.rotation * Vector3::ith(k, 1.0);
    Extent { center, half: Vector3::new(o.support(&axis(0)), o.support(&axis(1)), o.support(&axis(2))) }
}

fn overlap(center: f64, half: f64, limit: f64) -> Option<(f64, f64)> {
    let lo = (center - half).max(-limit);
    let hi = (center + half).min(limit);
    (hi > lo).then_some((0.5 * (lo + hi), 0.5 * (hi - lo)))
}

impl ParallelGrip {
    /// A grip with `pad`s, fully open at `max_opening`, its jaws
    /// accelerating at most `max_acceleration` (m/s², of the opening).
    pub fn new(pad: PadGeometry, max_opening: f64, max_acceleration: f64) -> Self {
        Self {
            pad,
            max_opening,
            max_acceleration,
            opening: max_opening,
            jaw_velocity: 0.0,
            motion: HandMotion::default(),
            pad_diagonal: (pad.width, pad.height, pad.width.hypot(pad.height)),
        }
    }

    /// The finger opening, m.
    pub fn opening(&self) -> f64 {
        self.opening
    }

    /// The object lying between the pads (centre between the fingers, its
    /// extent overlapping the pads), if any.
    fn between(&self, world: &World, grasp: &Isometry3<f64>) -> Option<(usize, Extent)> {
        let reach = 0.5 * self.pad_diagonal.2.hypot(self.opening);
        (0..world.objects.len()).find_map(|i| {
            // Broad phase: the pads' bounding sphere against the object's.
            let o = &world.objects[i];
            let radius = 0.5 * (o.size[0] * o.size[0] + o.size[1] * o.size[1] + o.size[2] * o.size[2]).sqrt();
            if (o.pose.translation.vector - grasp.translation.vector).norm() > reach + radius {
                return None;
            }
            let e = extent(world, i, grasp);
            // It fits between the fingers (else a finger is on it, not beside
            // it: a collision, not a grasp), it reaches the pads across x (a
            // cylinder touches along its axis line, which must lie on the
            // pad) and along z.
            let gripped = matches!(o.phase, Phase::Gripped { .. });
            let fits = e.center.y.abs() + e.half.y <= 0.5 * self.opening + 1e-9;
            let across = match o.shape {
                Shape::Cylinder => e.center.x.abs() < 0.5 * self.pad.width,
                Shape::Box => e.center.x.abs() < 0.5 * self.pad.width + e.half.x,
            };
            let inside = (fits || gripped) && across && e.center.z.abs() < 0.5 * self.pad.height + e.half.z;
            inside.then_some((i, e))
        })
    }

    /// Where a stuck object is held and with what: rigid pads hold it at
    /// its `anchor` with what it `needed` (the support carrying what pushes
    /// down while it rests, `on_support.1`); compliant ones shear under the
    /// load, so it hangs below its anchor by load/2k, and on its support
    /// (top `on_support.0`) the pads pull with k times their shear until it
    /// lifts off. `patch` is the contact patch's centre, `y_axis` the squeeze axis.
    fn hold(
        &self,
        o: &crate::world::Object,
        anchor: &Isometry3<f64>,
        mut needed: Vector3<f64>,
        (patch, y_axis): (&Vector3<f64>, &Vector3<f64>),
        (top, on_support): (f64, bool),
    ) -> Hold {
        match self.pad.shear_stiffness {
            None => {
                if on_support {
                    needed.z = needed.z.min(0.0);
                }
                let torque = y_axis.dot(&(o.pose.translation.vector - patch).cross(&needed)).abs();
                let pad_force = needed - y_axis * needed.dot(y_axis);
                Hold { held_at: anchor.translation.vector, pad_force, carried: needed, torque, supported: false }
            }
            Some(k) => {
                let k = 2.0 * k;
                let sag = -(needed - y_axis * needed.dot(y_axis)) / k;
                let mut x = anchor.translation.vector + sag;
                let rest_z = o.pose.translation.z + (top - o.bottom());
                let supported = x.z < rest_z;
                if supported {
                    x.z = rest_z;
                }
                let pad_force = -k * (x - anchor.translation.vector);
                let torque = y_axis.dot(&(x - patch).cross(&pad_force)).abs();
                // The squeeze axis's share the pads take rigidly.
                let carried = pad_force + y_axis * needed.dot(y_axis);
                Hold { held_at: x, pad_force, carried, torque, supported }
            }
        }
    }

    /// Advances the grip by `dt` with the grasp frame at `grasp` (world),
    /// the fingers driven towards `target` opening at `speed` with at most
    /// `force_limit` per pad. Every object other than the gripped one is
    /// left for [`World::step_free`].
    pub fn step(
        &mut self,
        world: &mut World,
        grasp: &Isometry3<f64>,
        dt: f64,
        target: f64,
        speed: f64,
        force_limit: f64,
    ) -> (GripStep, Option<usize>) {
        // The hand's velocity and acceleration, by differences.
        let position = grasp.translation.vector;
        let (velocity, acceleration) = self.motion.step(position, dt);

        // The jaws accelerate at most `max_acceleration` towards `speed` and
        // brake to stop at the target.
        let target = target.clamp(0.0, self.max_opening);
        let to_go = target - self.opening;
        let stop_speed = (2.0 * self.max_acceleration * to_go.abs()).sqrt();
        let wanted = to_go.signum() * speed.max(0.0).min(stop_speed).min(to_go.abs() / dt);
        let dv = self.max_acceleration * dt;
        self.jaw_velocity = wanted.clamp(self.jaw_velocity - dv, self.jaw_velocity + dv);
        let mut opening = (self.opening + self.jaw_velocity * dt).clamp(0.0, self.max_opening);
        if (to_go > 0.0 && opening > target) || (to_go < 0.0 && opening < target) || to_go == 0.0 {
            opening = target;
            self.jaw_velocity = 0.0;
        }
        let y_axis = grasp.rotation * Vector3::y();
        let mut none = GripStep { opening, contact: None, load: Vector3::zeros() };

        let (w, h, _) = self.pad_diagonal;
        if (w, h) != (self.pad.width, self.pad.height) {
            self.pad_diagonal = (self.pad.width, self.pad.height, self.pad.width.hypot(self.pad.height));
        }
        let Some((i, mut e)) = self.between(world, grasp) else {
            self.opening = opening;
            none.opening = opening;
            return (none, None);
        };
        let mut width = 2.0 * e.half.y;
        // A box standing askew is turned square to the pads as they close on
        // it (real jaws rotate it so; modelled as done on first touch).
        if opening < width
            && world.objects[i].shape == Shape::Box
            && !matches!(world.objects[i].phase, Phase::Gripped { .. })
        {
            let z = grasp.rotation * Vector3::z();
            let o = &mut world.objects[i];
            let upright = (o.pose.rotation * Vector3::z()).dot(&z).abs() > 1.0 - 1e-6;
            if upright {
                let x = grasp.rotation.inverse() * (o.pose.rotation * Vector3::x());
                let angle = x.y.atan2(x.x);
                let quarter = std::f64::consts::FRAC_PI_2;
                let turn = -(angle - (angle / quarter).round() * quarter);
                if turn.abs() > 1e-9 {
                    o.pose.rotation =
                        nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(z), turn)
                            * o.pose.rotation;
                    e = extent(world, i, grasp);
                    width = 2.0 * e.half.y;
                }
            }
        }
        // Closing on a resting object pushes it towards the middle (by at
        // most the fingers' travel: it fitted between them before).
        let free_room = (0.5 * opening - e.half.y).max(0.0);
        if e.center.y.abs() > free_room && !matches!(world.objects[i].phase, Phase::Gripped { .. }) {
            let shift = e.center.y.signum() * (e.center.y.abs() - free_room);
            world.objects[i].pose.translation.vector -= y_axis * shift;
            e.center.y -= shift;
        }
        let force_limit = force_limit.max(0.0);
        let mut force = 0.0;
        if opening < width {
            force = self.pad.stiffness * (width - opening);
            if force > force_limit {
                opening = width - force_limit / self.pad.stiffness;
                force = force_limit;
                self.jaw_velocity = 0.0;
            }
        }
        self.opening = opening;
        none.opening = opening;
        if force <= 0.0 {
            if matches!(world.objects[i].phase, Phase::Gripped { .. }) {
                world.objects[i].phase = Phase::Falling;
            }
            return (none, None);
        }

        // The contact patch on the pads.
        let squeeze = force / self.pad.stiffness;
        let (cx, hx) = match world.objects[i].shape {
            // A cylinder touches along a line, widened by the pads' give (Hertz-like).
            Shape::Cylinder => {
                let radius = 0.5 * world.objects[i].size[0];
                let b = (2.0 * radius * squeeze).sqrt().min(e.half.x);
                overlap(e.center.x, b, 0.5 * self.pad.width).unwrap_or((e.center.x, 0.0))
            }
            Shape::Box => overlap(e.center.x, e.half.x, 0.5 * self.pad.width).unwrap_or((e.center.x, 0.0)),
        };
        let Some((cz, hz)) = overlap(e.center.z, e.half.z, 0.5 * self.pad.height) else {
            return (none, None);
        };
        let area = 4.0 * hx.max(1e-4) * hz;
        let lever = (2.0 / 3.0) * (area / std::f64::consts::PI).sqrt();

        let top = world.support_top(i);
        let o = &mut world.objects[i];
        let (mut offset, was_sliding) = match o.phase {
            Phase::Gripped { offset, sliding } => (offset, sliding),
            _ => {
                o.velocity = velocity;
                (grasp.inverse() * o.pose, false)
            }
        };
        let m = o.mass;
        let on_support = o.bottom() <= top + 1e-6;
        // The force the fingers must apply for the object to follow the hand.
        let needed = m * (acceleration + GRAVITY * Vector3::z());
        let anchor = grasp * offset;
        // Where the object is held, and the pads' force on it: rigid pads
        // hold it at its anchor with what it needs (the support carrying
        // what pushes down); compliant ones shear under the load, so the
        // object hangs below its anchor by load/k, and on its support the
        // pads pull with k times their shear until it lifts off.
        let patch = grasp * Point3::new(cx, 0.0, cz);
        let on_it = on_support && velocity.z <= 1e-9;
        let hold = self.hold(o, &anchor, needed, (&patch.coords, &y_axis), (top, on_it));
        let Hold { held_at, pad_force, carried, torque, supported } = hold;
        let mu = if was_sliding { o.kinetic_friction } else { o.static_friction };
        let capacity = 2.0 * mu * force;
        let utilisation = (pad_force.norm() / capacity).powi(2) + (torque / (lever * capacity)).powi(2);
        // A slipping object keeps slipping (kinetic friction) until its
        // motion relative to the pads has stopped.
        let slip_speed = {
            let r = o.velocity - velocity;
            (r - y_axis * r.dot(&y_axis)).norm()
        };
        let mut sliding = utilisation > 1.0 || (was_sliding && slip_speed > 1e-6);
        let load;
        if !sliding {
            o.pose = Isometry3::from_parts(held_at.into(), anchor.rotation);
            o.velocity = velocity;
            if supported {
                o.velocity.z = 0.0;
            }
            load = -carried;
        } else {
            // Kinetic friction opposes the slip; gravity and the support act.
            let relative = o.velocity - velocity;
            let relative = relative - y_axis * relative.dot(&y_axis);
            let kinetic = 2.0 * o.kinetic_friction * force;
            let direction = if relative.norm() > 1e-6 {
                -relative.normalize()
            } else if pad_force.norm() > 1e-12 {
                pad_force.normalize()
            } else {
                Vector3::zeros()
            };
            let friction = direction * kinetic;
            let mut total = friction - m * GRAVITY * Vector3::z();
            if on_support {
                total.z = total.z.max(0.0);
            }
            let new_velocity = o.velocity + total / m * dt;
            let new_relative = new_velocity - velocity;
            let new_relative = new_relative - y_axis * new_relative.dot(&y_axis);
            if relative.norm() > 1e-6 && new_relative.dot(&relative) < 0.0 {
                // Friction brought the slip to rest within the step: stuck again.
                o.velocity = velocity;
                sliding = false;
            } else {
                o.velocity = new_velocity;
            }
            o.pose.translation.vector += o.velocity * dt;
            load = -friction;
        }
        // The support blocks the object: the pads slide along it instead.
        // (A compliant stick on the support stands on it already: placed
        // there, it is not pushed into it, whatever the rounding says.)
        let bottom = o.bottom();
        if bottom < top && (sliding || !supported) {
            o.pose.translation.z += top - bottom;
            o.velocity.z = o.velocity.z.max(0.0);
            sliding = true;
        }
        if sliding {
            // The new anchor: compliant pads stay sheared by the friction
            // they carry (−load = k·(anchor − pose)), so the spring takes
            // it over on sticking, without a jump.
            let shear = self.pad.shear_stiffness.map_or(Vector3::zeros(), |k| -load / (2.0 * k));
            let rotation = o.pose.rotation;
            let mut anchor = o.pose;
            anchor.translation.vector += shear;
            offset = grasp.inverse() * anchor;
            o.pose.rotation = rotation;
        }
        o.phase = Phase::Gripped { offset, sliding };
        let contact = GripContact {
            normal_force: force,
            center: [cx, cz],
            half_extent: [hx, hz],
            object: i,
            object_z: offset.translation.z,
            sliding,
        };
        // Still on the pads after the move?
        let z_axis = grasp.rotation * Vector3::z();
        let o = &world.objects[i];
        let after_z = z_axis.dot(&(o.pose.translation.vector - grasp.translation.vector));
        if overlap(after_z, o.support(&z_axis), 0.5 * self.pad.height).is_none() {
            world.objects[i].phase = Phase::Falling;
            return (none, None);
        }
        (GripStep { opening, contact: Some(contact), load }, Some(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{ObjectSpec, ObstacleSpec, Shape, WorldSpec};
    use nalgebra::Translation3;

    const PAD: PadGeometry = PadGeometry { width: 0.0204, height: 0.0476, stiffness: 2.0e4, shear_stiffness: None };

    fn world(mass: f64, mu_s: f64, mu_k: f64) -> World {
        World::new(&WorldSpec {
            seed: 1,
            noise: false,
            objects: vec![ObjectSpec {
                name: "bottle".into(),
                shape: Shape::Cylinder,
                position: [0.45, 0.0, 0.08],
                orientation: [0.0, 0.0, 0.0, 1.0],
                size: [0.05, 0.05, 0.16],
                mass,
                static_friction: mu_s,
                kinetic_friction: mu_k,
            }]
            .into(),
            obstacles: vec![ObstacleSpec {
                name: "table".into(),
                position: [0.45, 0.0, -0.01],
                orientation: [0.0, 0.0, 0.0, 1.0],
                size: [0.8, 1.2, 0.02],
            }]
            .into(),
        })
    }

    /// Closes on the bottle at `force` per pad, then lifts at 0.1 m/s for
    /// 1.7 s (0.16 m); returns how far the bottle rose.
    fn grasp_and_lift(w: &mut World, force: f64) -> f64 {
        let mut grip = ParallelGrip::new(PAD, 0.068, 0.32);
        let dt = 0.001;
        let mut g = Isometry3::from_parts(Translation3::new(0.45, 0.0, 0.08), Default::default());
        for _ in 0..1000 {
            grip.step(w, &g, dt, 0.0, 0.083, force);
        }
        let z0 = w.objects[0].pose.translation.z;
        for k in 0..1700 {
            // Smooth start: accelerate at 0.5 m/s² to 0.1 m/s.
            let v = (0.5 * k as f64 * dt).min(0.1);
            g.translation.z += v * dt;
            let (_, held) = grip.step(w, &g, dt, 0.0, 0.083, force);
            w.step_free(dt, held);
        }
        w.objects[0].pose.translation.z - z0
    }

    /// Closes on the bottle at `force` per pad with compliant pads, then
    /// lifts at 25 mm/s; the vertical load on the hand, per step.
    fn compliant_lift_loads(mass: f64, force: f64) -> (Vec<f64>, World) {
        let mut w = world(mass, 0.6, 0.45);
        let pad = PadGeometry { shear_stiffness: Some(5.0e3), ..PAD };
        let mut grip = ParallelGrip::new(pad, 0.068, 0.32);
        let dt = 0.001;
        let mut g = Isometry3::from_parts(Translation3::new(0.45, 0.0, 0.08), Default::default());
        for _ in 0..1000 {
            grip.step(&mut w, &g, dt, 0.0, 0.083, force);
        }
        let mut loads = Vec::new();
        for _ in 0..400 {
            g.translation.z += 0.025 * dt;
            let (s, held) = grip.step(&mut w, &g, dt, 0.0, 0.083, force);
            loads.push(-s.load.z);
            w.step_free(dt, held);
        }
        (loads, w)
    }

    /// Regression (issue 18): rigid pads went from no load to kinetic
    /// friction in the lift's first step, so a wrench sensor saw no static
    /// peak to drop from. Compliant pads shear: the load builds to 2μ_sF,
    /// then falls to 2μ_kF as the object slips and stays on the table.
    #[test]
    fn compliant_pads_show_the_static_peak_before_a_slip() {
        let force = 10.0;
        let (loads, w) = compliant_lift_loads(1.5, force);
        let peak = loads.iter().copied().fold(0.0, f64::max);
        assert!((peak - 2.0 * 0.6 * force).abs() < 0.5, "peak {peak} N, 2μsF = {}", 2.0 * 0.6 * force);
        let last = *loads.last().unwrap();
        assert!((last - 2.0 * 0.45 * force).abs() < 1e-9, "sliding at 2μkF: {last} N");
        let at = loads.iter().position(|&l| l == peak).unwrap();
        // The shear builds over 2μsF / 2k = 1.2 mm of lift: about 48 steps at 25 mm/s.
        assert!((40..60).contains(&at), "the peak after {at} steps");
        assert!(w.objects[0].bottom().abs() < 1e-9, "the bottle stayed on the table");
    }

    /// A bottle the grip holds is lifted once the pads' shear carries its
    /// weight and then hangs m·g/2k below where it was grasped: the load is
    /// its weight, no peak above it.
    #[test]
    fn compliant_pads_lift_a_held_object_after_their_shear() {
        let (loads, w) = compliant_lift_loads(0.5, 10.0);
        let weight = 0.5 * GRAVITY;
        let peak = loads.iter().copied().fold(0.0, f64::max);
        assert!(peak <= weight + 1e-9, "{peak} N over the weight {weight} N");
        assert!((loads.last().unwrap() - weight).abs() < 1e-9);
        let rose = w.objects[0].bottom();
        let sag = weight / 1.0e4;
        assert!((rose - (0.4 * 0.025 - sag)).abs() < 1e-9, "rose {rose} m, sag {sag} m");
        assert!(matches!(w.objects[0].phase, Phase::Gripped { sliding: false, .. }));
    }

    /// Regression (review): compliant pads that stick again after a slip
    /// take the friction over in their spring: the object does not jump
    /// against the hand (it did by (2μkF + mg)/2k, 1 mm here, with the
    /// anchor on the wrong side), and the load stays a load (it flipped to
    /// pushing the hand up).
    #[test]
    fn compliant_pads_stick_again_without_a_jump() {
        let (m, mu_s, mu_k) = (0.5, 0.6, 0.45);
        let mut w = world(m, mu_s, mu_k);
        let pad = PadGeometry { shear_stiffness: Some(5.0e3), ..PAD };
        let mut grip = ParallelGrip::new(pad, 0.068, 0.32);
        // 2μkF = 1.2 mg: it slips under 8 m/s² and sticks again after.
        let force = 1.2 * m * GRAVITY / (2.0 * mu_k);
        let dt = 0.001;
        let mut g = Isometry3::from_parts(Translation3::new(0.45, 0.0, 0.08), Default::default());
        for _ in 0..1000 {
            grip.step(&mut w, &g, dt, 0.0, 0.083, force);
        }
        let (mut v, mut slipped, mut last) = (0.0_f64, false, None::<f64>);
        for k in 0..1500 {
            let a = if (600..620).contains(&k) {
                8.0
            } else if v < 0.05 {
                0.5
            } else {
                0.0
            };
            v += a * dt;
            g.translation.z += v * dt;
            let (s, held) = grip.step(&mut w, &g, dt, 0.0, 0.083, force);
            w.step_free(dt, held);
            let c = s.contact.expect("still gripped");
            slipped |= c.sliding;
            let offset = w.objects[0].pose.translation.z - g.translation.z;
            if let Some(before) = last {
                // The hand pulls the object up, never the reverse.
                assert!(s.load.z < 1e-9, "step {k}: load {:?}", s.load);
                if k > 600 {
                    assert!(
                        (offset - before).abs() < 2e-4,
                        "step {k}: the object moved {} m against the hand",
                        offset - before
                    );
                }
            }
            last = Some(offset);
        }
        assert!(slipped, "the spike made it slip");
        assert!(matches!(w.objects[0].phase, Phase::Gripped { sliding: false, .. }), "and it stuck again");
    }

    #[test]
    fn the_slip_threshold_is_the_coulomb_limit() {
        // Two contacts hold m·(g + a) while 2 μ_s F exceeds it (a = 0.5 m/s² at the start).
        let (m, mu) = (0.5, 0.6);
        let limit = m * (GRAVITY + 0.5) / (2.0 * mu);
        let held = grasp_and_lift(&mut world(m, mu, 0.45), limit * 1.02);
        assert!(held > 0.155, "2% above the limit the bottle is lifted ({held} m)");
        let slipped = grasp_and_lift(&mut world(m, mu, 0.45), limit * 0.98);
        assert!(slipped < 0.01, "2% below the limit the pads slide along it ({slipped} m)");
    }

    #[test]
    fn a_gripped_object_stays_centred_and_follows_the_hand() {
        let mut w = world(0.5, 0.6, 0.45);
        w.objects[0].pose.translation.y = 0.006;
        let rose = grasp_and_lift(&mut w, 10.0);
        assert!((rose - 0.16).abs() < 0.005, "{rose}");
        assert!(w.objects[0].pose.translation.y.abs() < 1e-9, "pushed to the middle");
    }

    #[test]
    fn an_object_that_slips_out_falls_and_lands_on_the_table() {
        let mut w = world(1.5, 0.6, 0.45);
        grasp_and_lift(&mut w, 5.0);
        assert_eq!(w.objects[0].phase, Phase::Resting);
        assert!((w.objects[0].bottom()).abs() < 1e-9);
    }

    /// Regression (review): a bottle 25 mm aside does not fit between the
    /// open jaws (a finger comes down on it): it is neither grasped nor
    /// moved as the hand descends and closes.
    #[test]
    fn an_object_that_does_not_fit_between_the_jaws_is_not_pulled_in() {
        let mut w = world(0.5, 0.6, 0.45);
        w.objects[0].pose.translation.y = 0.025;
        let mut grip = ParallelGrip::new(PAD, 0.066, 0.32);
        let mut g = Isometry3::from_parts(Translation3::new(0.45, 0.0, 0.20), Default::default());
        for k in 0..3000 {
            g.translation.z = (0.20 - 0.0001 * k as f64).max(0.08);
            let target = if k > 1500 { 0.0 } else { 0.066 };
            let (s, held) = grip.step(&mut w, &g, 0.001, target, 0.083, 10.0);
            assert!(s.contact.is_none() && held.is_none(), "at step {k}");
            w.step_free(0.001, held);
        }
        assert_eq!(w.objects[0].pose.translation.y, 0.025);
    }

    #[test]
    fn the_squeeze_never_exceeds_the_force_limit() {
        let mut w = world(0.5, 0.6, 0.45);
        let mut grip = ParallelGrip::new(PAD, 0.068, 0.32);
        let g = Isometry3::from_parts(Translation3::new(0.45, 0.0, 0.08), Default::default());
        for _ in 0..1000 {
            let (s, _) = grip.step(&mut w, &g, 0.001, 0.0, 0.083, 12.0);
            if let Some(c) = s.contact {
                assert!(c.normal_force <= 12.0 + 1e-12);
            }
        }
        assert!((grip.opening() - (0.05 - 12.0 / PAD.stiffness)).abs() < 1e-12);
    }
}
