//! A three-finger hand on an upright object: the Barrett BH8-280's finger
//! kinematics, breakaway and squeeze, and the object held by the fingertips'
//! friction (PLATFORMS.md, "Barrett Hand BH8-280" and "Contact models").
//!
//! The grasp frame G is the tool centre point: the palm lies `palm_height`
//! above G along its z, the approach is G's −z. Each finger closes in its own
//! vertical plane from its proximal joint (a point of the palm, G's x–y) along
//! a horizontal closing direction set by the spread (F1 and F2 turn
//! symmetrically about their joints, F3 does not). Its fingertip moves inward
//! by u = L₁ sin θ_p + L₂ sin(θ_p + θ_d) and sits w = L₁ cos θ_p + L₂ cos(θ_p + θ_d)
//! below the palm, the distal joint coupled to the proximal one until the
//! breakaway (TorqueSwitch): once the torque about the proximal joint
//! exceeds its threshold, the proximal link stops and only the distal link
//! keeps closing; it is re-armed when the finger reopens to its stop.
//!
//! A fingertip touches the object where its closing line meets the object's
//! side; pressed further it squeezes it (stiffness `stiffness`) until its
//! motor's force limit. The fingers' forces balance each other across the
//! object: the normal forces are the largest balanced set within every
//! finger's limit. The object follows the hand while the fingertips' friction
//! — an 8-sided pyramid per contact, solved as a small linear program
//! ([`friction_capacity`]) only when the contact set or the forces change —
//! carries its weight and inertia (less what the table carries); beyond it
//! the fingertips slide along it with kinetic friction, and once its sides
//! leave the fingertip pads it is free and falls.
//!
//! Simplifications, said here once: the object's sides are vertical (an
//! upright box or cylinder), contacts are on the fingertip pads, horizontal
//! loads are caged by the fingers (only the vertical load is friction's),
//! and the object does not turn in the grasp.

use std::cell::Cell;

use nalgebra::{Isometry3, Point3, Vector2, Vector3};

use crate::{
    friction::{PointContact, friction_capacity},
    kinematics::SinCos,
    world::{GRAVITY, HandMotion, Phase, Shape, World},
};

/// The hand's geometry and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrettGeometry {
    /// Proximal joints of F1, F2, F3 in G's x–y, m.
    pub knuckles: [Vector2<f64>; 3],
    /// The palm's height above G, m.
    pub palm_height: f64,
    /// Proximal link length, m.
    pub proximal: f64,
    /// Distal link length to the fingertip pad's centre, m.
    pub distal: f64,
    /// Distal angle per proximal angle while coupled.
    pub coupling: f64,
    /// Largest proximal and distal angles, rad.
    pub max_angles: [f64; 2],
    /// Largest spread, rad.
    pub max_spread: f64,
    /// Proximal torque at which the breakaway releases the distal link, N·m.
    pub breakaway_torque: f64,
    /// Fingertip squeeze stiffness, N/m.
    pub stiffness: f64,
    /// Fingertip pad width (across the finger) and length (along it), m.
    pub pad: [f64; 2],
    /// The largest force a finger holding still resists (its drive is not
    /// back-drivable), N.
    pub hold_force: f64,
}

/// One finger's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Finger {
    /// Proximal angle, rad.
    pub proximal: f64,
    /// Distal angle, rad.
    pub distal: f64,
    /// Whether the breakaway has released the distal link.
    pub broken_away: bool,
    /// Normal force on the object, N (0 without contact).
    pub force: f64,
    /// Where its contact lies on its fingertip pad (along the pad's length, from its centre), m.
    pub contact_along: f64,
    /// Whether its fingertip touches the object.
    pub touching: bool,
    /// Its fingertip's inward travel and depth below the palm, m (as
    /// [`BarrettGeometry::tip`] gives them for its angles).
    pub tip: (f64, f64),
    /// The sines and cosines of θ_p and θ_p + θ_d near their last exact values.
    trig: TipTrig,
}

/// A finger's [`SinCos`] of θ_p and θ_p + θ_d: a cache, so any two are equal.
#[derive(Debug, Clone, Copy)]
struct TipTrig([SinCos; 2]);

impl Default for TipTrig {
    fn default() -> Self {
        TipTrig([SinCos::new(); 2])
    }
}

impl PartialEq for TipTrig {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// The hand's command: spread, three proximal targets, speed and three force limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandCommand {
    /// Spread, rad.
    pub spread: f64,
    /// Proximal targets of F1, F2, F3, rad.
    pub targets: [f64; 3],
    /// Finger speed, rad/s.
    pub speed: f64,
    /// Force limits of F1, F2, F3, N.
    pub force_limits: [f64; 3],
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandStep {
    /// The object held (every finger in contact can carry some of it), if any.
    pub held: Option<usize>,
    /// The force the object exerts on the hand, world frame, N.
    pub load: Vector3<f64>,
    /// Whether the fingertips slide along the object.
    pub sliding: bool,
    /// The object's centre height in G (for the fingertip pads' texture), m.
    pub object_z: f64,
}

/// The Barrett hand in the world.
#[derive(Debug, Clone)]
pub struct BarrettHand {
    /// Its geometry.
    pub geometry: BarrettGeometry,
    /// The fingers.
    pub fingers: [Finger; 3],
    /// The spread, rad.
    pub spread: f64,
    motion: HandMotion,
    /// The friction capacities (static, kinetic) for a unit vertical load,
    /// and the contact forces they were solved for.
    capacity: Option<([f64; 3], [f64; 2])>,
    /// The closing directions and the spread they are for (the spread
    /// moves only while the hand reshapes: no sine and cosine a tick).
    directions: Cell<(f64, [Vector2<f64>; 3])>,
    /// How far from the palm's axis an object may be for the fingers to
    /// reach it: the farthest knuckle and 10 cm, m.
    reach: f64,
}

impl BarrettGeometry {
    /// The closing directions (horizontal, unit, in G) of the three fingers
    /// at `spread` (one sine and cosine).
    pub fn directions(&self, spread: f64) -> [Vector2<f64>; 3] {
        let (s, c) = spread.sin_cos();
        [Vector2::new(-s, -c), Vector2::new(s, -c), Vector2::new(0.0, 1.0)]
    }

    /// The fingertip's inward travel and depth below the palm at (θ_p, θ_d).
    pub fn tip(&self, proximal: f64, distal: f64) -> (f64, f64) {
        self.tip_of(proximal.sin_cos(), (proximal + distal).sin_cos())
    }

    /// The tip from the sines and cosines of θ_p and θ_p + θ_d.
    fn tip_of(&self, (s1, c1): (f64, f64), (s2, c2): (f64, f64)) -> (f64, f64) {
        (self.proximal * s1 + self.distal * s2, self.proximal * c1 + self.distal * c2)
    }

    /// [`BarrettGeometry::tip`] from a finger's cached sines and cosines, and
    /// the derivatives of the inward travel by θ_p and by θ_d (the coupled
    /// and the distal link's levers).
    fn tip_near(&self, trig: &mut TipTrig, proximal: f64, distal: f64) -> ((f64, f64), (f64, f64)) {
        let (first, second) = (trig.0[0].at(proximal), trig.0[1].at(proximal + distal));
        let tip = self.tip_of(first, second);
        (tip, (tip.1, self.distal * second.1))
    }
}

/// Where along a finger's closing line (from its joint) the object's side is,
/// or `None` if the line misses it; `c` is the object's centre in G.
fn side_along(
    world: &World,
    i: usize,
    c: &Point3<f64>,
    grasp: &Isometry3<f64>,
    knuckle: &Vector2<f64>,
    d: &Vector2<f64>,
    half_pad: f64,
) -> Option<f64> {
    let o = &world.objects[i];
    let rel = Vector2::new(c.x, c.y) - knuckle;
    let t0 = rel.dot(d);
    let lateral = (rel - d * t0).norm();
    match o.shape {
        Shape::Cylinder => {
            let r = 0.5 * o.size[0];
            (lateral <= r + half_pad).then(|| t0 - (r * r - lateral.min(r).powi(2)).sqrt())
        }
        Shape::Box => {
            let dir = grasp.rotation * Vector3::new(d.x, d.y, 0.0);
            let across = grasp.rotation * Vector3::new(-d.y, d.x, 0.0);
            (lateral <= o.support(&across) + half_pad).then(|| t0 - o.support(&dir))
        }
    }
}

impl BarrettHand {
    /// A hand with `geometry`, fingers open, spread 0.
    pub fn new(geometry: BarrettGeometry) -> Self {
        let open = Finger { tip: geometry.tip(0.0, 0.0), ..Finger::default() };
        Self {
            geometry,
            fingers: [open; 3],
            spread: 0.0,
            motion: HandMotion::default(),
            capacity: None,
            directions: Cell::new((0.0, geometry.directions(0.0))),
            reach: geometry.knuckles.iter().map(|k| k.norm()).fold(0.0, f64::max) + 0.1,
        }
    }

    /// The fingers' closing directions at the present spread
    /// ([`BarrettGeometry::directions`]).
    pub fn directions(&self) -> [Vector2<f64>; 3] {
        let (at, dirs) = self.directions.get();
        if at == self.spread {
            return dirs;
        }
        let dirs = self.geometry.directions(self.spread);
        self.directions.set((self.spread, dirs));
        dirs
    }

    /// The object the fingertips can reach (its vertical extent overlapping
    /// the pads) nearest the palm's axis, if any, its centre in G and its
    /// half extent along G's z (`z`, world frame).
    fn candidate(&self, world: &World, grasp: &Isometry3<f64>, z: &Vector3<f64>) -> Option<(usize, Point3<f64>, f64)> {
        let reach = self.reach;
        // The nearest to the palm's axis of those within the fingers' reach.
        (0..world.objects.len())
            .filter_map(|i| {
                let o = &world.objects[i];
                let c = grasp.inverse_transform_point(&Point3::from(o.pose.translation.vector));
                let near = c.coords.xy().norm();
                if near >= reach {
                    return None;
                }
                let half = o.support(z);
                (c.z.abs() < 0.5 * self.geometry.pad[1] + half + 0.05).then_some((i, c, near, half))
            })
            .min_by(|a, b| a.2.total_cmp(&b.2))
            .map(|(i, c, _, half)| (i, c, half))
    }

    /// Advances the hand by `dt` with G at `grasp` (world).
    pub fn step(&mut self, world: &mut World, grasp: &Isometry3<f64>, dt: f64, cmd: &HandCommand) -> HandStep {
        let g = self.geometry;
        let position = grasp.translation.vector;
        let (velocity, acceleration) = self.motion.step(position, dt);

        // The spread moves at the finger speed (its own motor).
        let spread_target = cmd.spread.clamp(0.0, g.max_spread);
        let ds = cmd.speed.max(0.0) * dt;
        self.spread = if spread_target > self.spread {
            (self.spread + ds).min(spread_target)
        } else {
            (self.spread - ds).max(spread_target)
        };

        let z_axis = grasp.rotation * Vector3::z();
        let candidate = self.candidate(world, grasp, &z_axis);
        let object = candidate.map(|(i, _, _)| i);
        let centre = candidate.map_or(Point3::origin(), |(_, c, _)| c);
        // The object's height range in G, for whether a fingertip pad overlaps it.
        let extent = candidate.map(|(o, _, half)| {
            let ob = &world.objects[o];
            (z_axis.dot(&(ob.pose.translation.vector - grasp.translation.vector)), half)
        });
        let mut squeeze = [0.0; 3];
        let mut caps = [0.0; 3];
        let dirs = self.directions();
        for (i, f) in self.fingers.iter_mut().enumerate() {
            let d = dirs[i];
            let tip_z = g.palm_height - f.tip.1;
            let overlaps = extent.is_some_and(|(oz, half)| (oz - tip_z).abs() < half + 0.5 * g.pad[1]);
            let side = object
                .filter(|_| overlaps)
                .and_then(|o| side_along(world, o, &centre, grasp, &g.knuckles[i], &d, 0.5 * g.pad[0]));
            let target = cmd.targets[i].clamp(0.0, g.max_angles[0]);
            let step = cmd.speed.max(0.0) * dt;
            // Reopened to the stop: the breakaway is re-armed.
            if f.broken_away && target <= 1e-3 && f.proximal <= 1e-3 {
                f.broken_away = false;
            }
            let closing = target > f.proximal || (f.broken_away && target >= f.proximal);
            let (mut p, mut q) = (f.proximal, f.distal);
            if closing && f.broken_away {
                q = (q + step).min(g.max_angles[1]);
            } else if target >= p {
                p = (p + step).min(target);
                q = (p * g.coupling).min(g.max_angles[1]);
            } else {
                // Opening: the distal link returns to its coupled angle at the finger speed.
                p = (p - step).max(target);
                q = (q - step).max(p * g.coupling).min(g.max_angles[1]);
            }
            let limit = cmd.force_limits[i].max(0.0);
            // A finger holding still is rigid: its worm drive is not back-drivable.
            let held = (target - p).abs() < 1e-9 && !closing;
            caps[i] = if held { g.hold_force } else { limit };
            // (Its angles move by millirads a tick: no library trigonometry.)
            let (mut tip, (du_p, du_q)) = g.tip_near(&mut f.trig, p, q);
            let u = tip.0;
            let mut force = 0.0;
            if let Some(side) = side {
                let depth = u - side;
                if depth > 0.0 {
                    force = g.stiffness * depth;
                    if force > limit && !held {
                        // The motor stalls: back off to where the force is the limit.
                        let excess = (force - limit) / g.stiffness;
                        if f.broken_away {
                            q -= excess / du_q.max(1e-6);
                        } else {
                            p -= excess / (du_p + g.coupling * du_q).max(1e-6);
                            q = (p * g.coupling).min(g.max_angles[1]);
                        }
                        (p, q) = (p.max(0.0), q.max(0.0));
                        tip = g.tip_near(&mut f.trig, p, q).0; // backed off: where the fingertip really is
                        force = if tip.0 - side > excess_tolerance(limit, g.stiffness) {
                            // Still inside it at the stop: the object is wider than
                            // the open hand; the fingers are on it, not around it.
                            0.0
                        } else {
                            limit
                        };
                    }
                    // The proximal link's torque past the threshold: breakaway.
                    if !f.broken_away && force * (g.proximal + g.distal) >= g.breakaway_torque {
                        f.broken_away = true;
                    }
                }
            }
            f.proximal = p;
            f.distal = q;
            f.tip = tip;
            f.touching = force > 0.0;
            squeeze[i] = force;
            f.contact_along = g.palm_height - tip.1;
        }

        // The largest balanced set of normal forces within what each
        // touching finger can give (its motor's limit; a held finger, rigid,
        // whatever its hold allows: the object is pushed into it).
        let caps = [0, 1, 2].map(|k| if squeeze[k] > 0.0 { caps[k].max(squeeze[k]) } else { 0.0 });
        let balanced = balance(&dirs, &caps);
        for (f, b) in self.fingers.iter_mut().zip(balanced) {
            f.force = b;
        }
        let none = HandStep { held: None, load: Vector3::zeros(), sliding: false, object_z: 0.0 };
        let Some(i) = object else { return none };
        let touching = balanced.iter().filter(|f| **f > 0.0).count();
        if touching < 2 {
            if matches!(world.objects[i].phase, Phase::Gripped { .. }) {
                world.objects[i].phase = Phase::Falling;
            } else {
                // Fingers that touch a resting object without balancing each
                // other push it along its support, against its friction there.
                let o = &mut world.objects[i];
                let resist = SUPPORT_FRICTION * o.mass * GRAVITY;
                let mut push = Vector2::zeros();
                for (k, f) in self.fingers.iter_mut().enumerate() {
                    if squeeze[k] > 0.0 {
                        f.force = squeeze[k].min(resist);
                        push += dirs[k] * (squeeze[k] / g.stiffness);
                    }
                }
                o.pose.translation.vector += grasp.rotation * Vector3::new(push.x, push.y, 0.0);
            }
            self.capacity = None;
            return none;
        }

        // The friction capacity for a vertical load, re-solved only when the
        // contact set or a force changes by more than 1 %.
        let stale = self.capacity.is_none_or(|(forces, _)| {
            forces.iter().zip(&balanced).any(|(a, b)| (a - b).abs() > 0.01 * a.max(*b) || (*a > 0.0) != (*b > 0.0))
        });
        if stale {
            let o = &world.objects[i];
            let center = o.pose.translation.vector;
            let mut contacts = [PointContact {
                position: Vector3::zeros(),
                normal: Vector3::zeros(),
                normal_force: 0.0,
                friction: 0.0,
            }; 3];
            let mut n = 0;
            for (k, f) in balanced.iter().enumerate() {
                if *f <= 0.0 {
                    continue;
                }
                let d = dirs[k];
                let side = side_along(world, i, &centre, grasp, &g.knuckles[k], &d, 0.5 * g.pad[0]).unwrap_or(0.0);
                let at = g.knuckles[k] + d * side;
                let point = grasp * Point3::new(at.x, at.y, self.fingers[k].contact_along);
                contacts[n] = PointContact {
                    position: point.coords - center,
                    normal: grasp.rotation * Vector3::new(d.x, d.y, 0.0),
                    normal_force: *f,
                    friction: o.static_friction,
                };
                n += 1;
            }
            let up = Vector3::z();
            let stat = friction_capacity(&contacts[..n], &up, &Vector3::zeros());
            for c in contacts[..n].iter_mut() {
                c.friction = o.kinetic_friction;
            }
            let kin = friction_capacity(&contacts[..n], &up, &Vector3::zeros());
            self.capacity = Some((balanced, [stat, kin]));
        }
        let [stat, kin] = self.capacity.map_or([0.0; 2], |(_, c)| c);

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
        let mut needed = m * (acceleration.z + GRAVITY);
        if on_support && velocity.z <= 1e-9 {
            needed = needed.min(0.0);
        }
        let slip_speed = (o.velocity.z - velocity.z).abs();
        let capacity = if was_sliding { kin } else { stat };
        let mut sliding = needed.abs() > capacity || (was_sliding && slip_speed > 1e-6);
        let load_z;
        if !sliding {
            o.pose = grasp * offset;
            o.velocity = velocity;
            load_z = -needed;
        } else {
            // Kinetic friction opposes the slip; gravity and the support act.
            let relative = o.velocity.z - velocity.z;
            let friction = if relative.abs() > 1e-6 { -relative.signum() * kin } else { needed.signum() * kin };
            let mut total = friction - m * GRAVITY;
            if on_support {
                total = total.max(0.0);
            }
            let new_velocity = o.velocity.z + total / m * dt;
            if relative.abs() > 1e-6 && (new_velocity - velocity.z) * relative < 0.0 {
                o.velocity.z = velocity.z;
                sliding = false;
            } else {
                o.velocity.z = new_velocity;
            }
            // Caged across: the object follows the hand horizontally.
            o.velocity.x = velocity.x;
            o.velocity.y = velocity.y;
            o.pose.translation.vector += o.velocity * dt;
            load_z = -friction;
        }
        let bottom = o.bottom();
        if bottom < top {
            o.pose.translation.z += top - bottom;
            o.velocity.z = o.velocity.z.max(0.0);
            sliding = true;
        }
        if sliding {
            offset = grasp.inverse() * o.pose;
        }
        o.phase = Phase::Gripped { offset, sliding };
        // Still on the pads?
        let half = o.support(&z_axis);
        let oz = z_axis.dot(&(o.pose.translation.vector - position));
        let on_pads = self.fingers.iter().any(|f| f.touching && (oz - f.contact_along).abs() < half + 0.5 * g.pad[1]);
        if !on_pads {
            world.objects[i].phase = Phase::Falling;
            self.capacity = None;
            return none;
        }
        let load = Vector3::new(0.0, 0.0, load_z) - m * Vector3::new(acceleration.x, acceleration.y, 0.0);
        HandStep { held: Some(i), load, sliding, object_z: oz }
    }
}

/// The largest normal forces f with Σ f_k d_k = 0 and 0 ≤ f_k ≤ `squeeze`_k.
/// Two opposing fingers balance at the smaller force; three fingers by the
/// null space of their directions; anything that cannot balance (all on one
/// side) holds nothing.
fn balance(dirs: &[Vector2<f64>; 3], squeeze: &[f64; 3]) -> [f64; 3] {
    let active: Vec3Mask = [squeeze[0] > 0.0, squeeze[1] > 0.0, squeeze[2] > 0.0];
    let count = active.iter().filter(|a| **a).count();
    let mut out = [0.0; 3];
    if count == 2 {
        let (a, b) = match active {
            [true, true, false] => (0, 1),
            [true, false, true] => (0, 2),
            _ => (1, 2),
        };
        if dirs[a].dot(&dirs[b]) < -0.99 {
            let f = squeeze[a].min(squeeze[b]);
            out[a] = f;
            out[b] = f;
        }
        return out;
    }
    if count == 3 && dirs[0].dot(&dirs[1]) > 0.99 && dirs[0].dot(&dirs[2]) < -0.99 {
        // F1 and F2 side by side against F3: f₁ + f₂ = f₃, shared in
        // proportion to what each can give.
        let pair = squeeze[0] + squeeze[1];
        let f3 = squeeze[2].min(pair);
        return [squeeze[0] * f3 / pair, squeeze[1] * f3 / pair, f3];
    }
    if count == 3 {
        // v spans the null space of [d₁ d₂ d₃] (2×3): the cross product of its rows.
        let rows = [Vector3::new(dirs[0].x, dirs[1].x, dirs[2].x), Vector3::new(dirs[0].y, dirs[1].y, dirs[2].y)];
        let mut v = rows[0].cross(&rows[1]);
        if v.iter().all(|x| *x <= 1e-12) {
            v = -v;
        }
        if v.iter().all(|x| *x > 1e-12) {
            let scale = (0..3).map(|k| squeeze[k] / v[k]).fold(f64::INFINITY, f64::min);
            for k in 0..3 {
                out[k] = v[k] * scale;
            }
        }
    }
    out
}

type Vec3Mask = [bool; 3];

/// How far (m) a fingertip may still press into the object after backing
/// off to its force limit: the squeeze that limit gives, and a hair more.
fn excess_tolerance(limit: f64, stiffness: f64) -> f64 {
    limit / stiffness + 1e-6
}

/// Friction between a resting object and its support (the table), for what
/// a finger that pushes it alone feels (**assumed**: 0.3).
const SUPPORT_FRICTION: f64 = 0.3;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{ObjectSpec, ObstacleSpec, WorldSpec};
    use nalgebra::Translation3;

    /// F1 and F2's joints: 50 mm from the centre, as F3's.
    const KNUCKLE_Y: f64 = 0.043_301_270_189_221_93;

    /// The BH8-280 as the PA-10 platform uses it (the figures live in its bundle).
    pub(crate) fn geometry() -> BarrettGeometry {
        BarrettGeometry {
            knuckles: [Vector2::new(0.025, KNUCKLE_Y), Vector2::new(-0.025, KNUCKLE_Y), Vector2::new(0.0, -0.05)],
            palm_height: 0.125,
            proximal: 0.0699,
            distal: 0.058,
            coupling: 48.0 / 140.0,
            max_angles: [140f64.to_radians(), 48f64.to_radians()],
            max_spread: std::f64::consts::PI,
            breakaway_torque: 1.0,
            stiffness: 2.0e4,
            pad: [0.0204, 0.0442],
            hold_force: 40.0,
        }
    }

    fn world(mass: f64, mu: f64) -> World {
        World::new(&WorldSpec {
            seed: 1,
            noise: false,
            objects: vec![ObjectSpec {
                name: "bottle".into(),
                shape: Shape::Cylinder,
                position: [0.5, 0.0, 0.08],
                orientation: [0.0, 0.0, 0.0, 1.0],
                size: [0.05, 0.05, 0.16],
                mass,
                static_friction: mu,
                kinetic_friction: 0.75 * mu,
            }]
            .into(),
            obstacles: vec![ObstacleSpec {
                name: "table".into(),
                position: [0.5, 0.0, -0.01],
                orientation: [0.0, 0.0, 0.0, 1.0],
                size: [0.8, 1.2, 0.02],
            }]
            .into(),
        })
    }

    /// Closes with per-finger force limits `limits` at the Y spread, then
    /// lifts 0.15 m; returns how far the object rose.
    fn grasp_and_lift(w: &mut World, limits: [f64; 3]) -> f64 {
        let spread = (0.025f64 / KNUCKLE_Y).atan();
        let mut hand = BarrettHand::new(geometry());
        let mut g = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.08), Default::default());
        let cmd = HandCommand { spread, targets: [1.0; 3], speed: 1.0, force_limits: limits };
        for _ in 0..1500 {
            let s = hand.step(w, &g, 0.001, &cmd);
            w.step_free(0.001, s.held);
        }
        let z0 = w.objects[0].pose.translation.z;
        for k in 0..1700 {
            g.translation.z += (0.5 * k as f64 * 0.001).min(0.1) * 0.001;
            let s = hand.step(w, &g, 0.001, &cmd);
            w.step_free(0.001, s.held);
        }
        w.objects[0].pose.translation.z - z0
    }

    /// The fingertips' trigonometry near the last exact values (commit
    /// 764511f: "to rounding") and the cached closing directions against
    /// the library's over random walks of the finger angles and the spread,
    /// stopping often: the tip and its levers agree to 1e-16 m, the
    /// directions bit for bit.
    #[test]
    fn fingertips_and_directions_are_the_plain_ones_along_random_walks() {
        let g = geometry();
        let mut hand = BarrettHand::new(g);
        let mut rng = crate::Rng::new(73);
        let step = |rng: &mut crate::Rng| match rng.next_u64() % 4 {
            0 => 0.0,
            1 => 4e-3 * (rng.uniform() - 0.5),
            2 => 0.03 * (rng.uniform() - 0.5),
            _ => 0.5 * (rng.uniform() - 0.5),
        };
        let (mut p, mut q) = (0.0_f64, 0.0_f64);
        let mut worst: f64 = 0.0;
        for _ in 0..100_000 {
            p = (p + step(&mut rng)).clamp(0.0, g.max_angles[0]);
            q = (q + step(&mut rng)).clamp(0.0, g.max_angles[1]);
            let (tip, (du_p, du_q)) = g.tip_near(&mut hand.fingers[0].trig, p, q);
            let plain = g.tip(p, q);
            let lever = g.distal * (p + q).cos();
            worst = worst.max((tip.0 - plain.0).abs()).max((tip.1 - plain.1).abs());
            worst = worst.max((du_p - plain.1).abs()).max((du_q - lever).abs());
            if rng.uniform() < 0.3 {
                hand.spread = (hand.spread + step(&mut rng)).clamp(0.0, g.max_spread);
            }
            let (cached, plain) = (hand.directions(), g.directions(hand.spread));
            for (a, b) in cached.iter().zip(&plain) {
                assert_eq!((a.x.to_bits(), a.y.to_bits()), (b.x.to_bits(), b.y.to_bits()), "spread {}", hand.spread);
            }
        }
        assert!(worst <= 1e-16, "{worst:e} m");
    }

    #[test]
    fn three_fingers_balance_and_hold_within_their_friction() {
        // Balanced Y: f, f, 2 f cos α; the vertical capacity is μ (2 f + 2 f cos α).
        let alpha = (0.025f64 / KNUCKLE_Y).atan();
        let (m, mu) = (0.5, 0.6);
        let needed = m * (GRAVITY + 0.5);
        let f = needed / (mu * (2.0 + 2.0 * alpha.cos()));
        let limits = |k: f64| [k * f, k * f, k * 2.0 * f * alpha.cos()];
        let held = grasp_and_lift(&mut world(m, mu), limits(1.03));
        assert!(held > 0.15, "3 % above the friction limit it is lifted ({held} m)");
        let slipped = grasp_and_lift(&mut world(m, mu), limits(0.97));
        assert!(slipped < 0.01, "3 % below it the fingertips slide along it ({slipped} m)");
    }

    #[test]
    fn forces_balance_across_the_object() {
        let alpha = (0.025f64 / KNUCKLE_Y).atan();
        let g = geometry();
        let dirs = g.directions(alpha);
        let b = balance(&dirs, &[10.0, 10.0, 10.0]);
        let sum = dirs[0] * b[0] + dirs[1] * b[1] + dirs[2] * b[2];
        assert!(sum.norm() < 1e-9, "{sum}");
        assert!((b[2] - 10.0).abs() < 1e-9 && (b[0] - 10.0 / (2.0 * alpha.cos())).abs() < 1e-9, "{b:?}");
        assert_eq!(balance(&dirs, &[10.0, 0.0, 0.0]), [0.0; 3], "one finger holds nothing");
        // Spread 0: F1 and F2 side by side against F3 (regression: nothing balanced there).
        let parallel = g.directions(0.0);
        assert_eq!(balance(&parallel, &[10.0, 10.0, 30.0]), [10.0, 10.0, 20.0]);
        assert_eq!(balance(&parallel, &[10.0, 10.0, 8.0]), [4.0, 4.0, 8.0]);
    }

    #[test]
    fn the_breakaway_stops_the_proximal_link_and_rearms_when_reopened() {
        let mut w = world(0.5, 0.6);
        let mut hand = BarrettHand::new(geometry());
        let g = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.08), Default::default());
        let spread = (0.025f64 / KNUCKLE_Y).atan();
        let close = HandCommand { spread, targets: [1.5; 3], speed: 1.0, force_limits: [15.0; 3] };
        for _ in 0..2000 {
            hand.step(&mut w, &g, 0.001, &close);
        }
        let f = hand.fingers[2];
        assert!(f.broken_away, "{f:?}");
        assert!(f.distal > f.proximal * geometry().coupling + 1e-6, "the distal link closed on alone: {f:?}");
        let open = HandCommand { targets: [0.0; 3], ..close };
        for _ in 0..3000 {
            hand.step(&mut w, &g, 0.001, &open);
        }
        assert!(!hand.fingers[2].broken_away);
    }
}
