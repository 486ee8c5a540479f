//! How much load a multi-finger grasp's friction holds (PLATFORMS.md,
//! "Contact models"): the small linear feasibility check for three (up to
//! [`MAX_CONTACTS`]) point contacts, each with an 8-sided friction pyramid.
//!
//! The hand's squeeze sets every contact's normal force; the normal forces
//! balance each other and are not unknowns here. What is asked is whether
//! tangential forces, each inside its contact's pyramid, can balance a load
//! wrench, and up to which multiple of it: [`friction_capacity`] returns the
//! largest `s` with `s · load` held, so a grasp holds its load while `s ≥ 1`.
//!
//! The pyramid is inscribed in the Coulomb cone |t| ≤ μ·f: its 8 edges have
//! length μ·f and are 45° apart in the tangent plane, the first along the
//! load force's projection onto it (else world z's, else a fixed
//! perpendicular). A load along an edge is thus held exactly as by the cone;
//! any other direction at least cos 22.5° ≈ 0.924 of it.
//!
//! The linear program is solved by a dense simplex on fixed-size arrays (no
//! allocation), with Bland's rule (lowest index entering and leaving) and a
//! fixed elimination order, so the same input gives bit-identical results
//! and degenerate vertices do not cycle.

use std::f64::consts::FRAC_1_SQRT_2;

use nalgebra::Vector3;

/// One point contact of a finger on an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointContact {
    /// The contact point relative to the object's centre of mass, world
    /// axes, m.
    pub position: Vector3<f64>,
    /// The contact normal, unit, pointing into the object.
    pub normal: Vector3<f64>,
    /// The normal force the finger presses with, N, ≥ 0 (set by the hand's
    /// squeeze).
    pub normal_force: f64,
    /// The friction coefficient μ at this contact.
    pub friction: f64,
}

/// The most contacts [`friction_capacity`] considers; further ones are
/// ignored.
pub const MAX_CONTACTS: usize = 4;

/// Edges of each contact's friction pyramid.
const EDGES: usize = 8;
/// Equality rows: three of force, three of torque.
const EQUALITIES: usize = 6;
/// Tableau rows: the equalities, then one `Σ_j λ_ij ≤ 1` per contact.
const ROWS: usize = EQUALITIES + MAX_CONTACTS;
/// Tableau columns: the edge weights λ_ij, the load multiple, one slack per contact.
const COLS: usize = EDGES * MAX_CONTACTS + 1 + MAX_CONTACTS;
/// Zero, for the scaled tableau (its entries are of order one).
const TOL: f64 = 1e-12;
/// Below this fraction of its length, a projection onto a tangent plane has
/// no direction.
const DIRECTION_TOL: f64 = 1e-9;
/// A backstop only: Bland's rule terminates long before.
const MAX_PIVOTS: usize = 1000;
/// A dropped (redundant) row's basic variable.
const NONE: usize = usize::MAX;

/// cos and sin of j·45°, exact at the axes so that opposite and
/// perpendicular edges are exactly so.
const EDGE_COS: [f64; EDGES] = [1.0, FRAC_1_SQRT_2, 0.0, -FRAC_1_SQRT_2, -1.0, -FRAC_1_SQRT_2, 0.0, FRAC_1_SQRT_2];
const EDGE_SIN: [f64; EDGES] = [0.0, FRAC_1_SQRT_2, 1.0, FRAC_1_SQRT_2, 0.0, -FRAC_1_SQRT_2, -1.0, -FRAC_1_SQRT_2];

/// The largest s ≥ 0 such that tangential contact forces t_i, each inside
/// the 8-sided friction pyramid inscribed in its cone (|t_i| ≤ μ_i f_i,
/// edges of length μ_i f_i along 8 directions 45° apart in the tangent
/// plane; the first edge along the projection of `load_force` onto the
/// tangent plane if non-zero, else of world z, else of the world axis least
/// aligned with the normal — so the result is deterministic and, for a load
/// along an edge, exact), satisfy
///
///   Σ t_i = s · load_force  and  Σ position_i × t_i = s · load_torque.
///
/// The normal forces are given (they balance each other through the squeeze
/// and are not part of the linear program); negative normal forces or
/// friction coefficients count as zero, and so does a contact with a zero
/// normal. Returns 0 if only s = 0 is feasible, [`f64::INFINITY`] if the
/// load is zero, NaN if an input is not finite. Allocates nothing; of more
/// than [`MAX_CONTACTS`] contacts, the first [`MAX_CONTACTS`] are used.
pub fn friction_capacity(contacts: &[PointContact], load_force: &Vector3<f64>, load_torque: &Vector3<f64>) -> f64 {
    solve(contacts, load_force, load_torque).capacity
}

/// The optimum: the capacity and the tangential forces that reach it.
struct Solution {
    capacity: f64,
    /// Per contact, the tangential force at the capacity (zero when the
    /// capacity is 0 or infinite).
    #[cfg_attr(not(test), allow(dead_code))]
    tangential: [Vector3<f64>; MAX_CONTACTS],
    /// Phase II's pivots.
    #[cfg_attr(not(test), allow(dead_code))]
    pivots: usize,
}

fn solve(contacts: &[PointContact], load_force: &Vector3<f64>, load_torque: &Vector3<f64>) -> Solution {
    let none = |capacity| Solution { capacity, tangential: [Vector3::zeros(); MAX_CONTACTS], pivots: 0 };
    let contacts = &contacts[..contacts.len().min(MAX_CONTACTS)];
    let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    if !finite(load_force)
        || !finite(load_torque)
        || contacts.iter().any(|c| {
            !finite(&c.position) || !finite(&c.normal) || !c.normal_force.is_finite() || !c.friction.is_finite()
        })
    {
        return none(f64::NAN);
    }
    if *load_force == Vector3::zeros() && *load_torque == Vector3::zeros() {
        return none(f64::INFINITY);
    }

    // Each contact's largest tangential force, its unit normal and the first
    // two edge directions.
    let n = contacts.len();
    let mut cap = [0.0; MAX_CONTACTS];
    let mut frame = [(Vector3::zeros(), Vector3::zeros()); MAX_CONTACTS];
    for (i, c) in contacts.iter().enumerate() {
        let length = c.normal.norm();
        if length == 0.0 {
            continue;
        }
        let normal = c.normal / length;
        cap[i] = c.normal_force.max(0.0) * c.friction.max(0.0);
        let u = tangent(&normal, load_force).or_else(|| tangent(&normal, &Vector3::z())).unwrap_or_else(|| {
            // The world axis least aligned with the normal (lowest first).
            let k = (0..3).fold(0, |k, j| if normal[j].abs() < normal[k].abs() { j } else { k });
            tangent(&normal, &Vector3::ith(k, 1.0)).unwrap_or_else(Vector3::x)
        });
        frame[i] = (u, normal.cross(&u));
    }
    let force_scale = cap[..n].iter().fold(0.0_f64, |m, &c| m.max(c));
    if force_scale == 0.0 {
        return none(0.0);
    }
    // Scale: forces by the strongest contact, torques also by the longest
    // lever, so the tableau's entries are of order one.
    let lever = (0..n).filter(|&i| cap[i] > 0.0).fold(0.0_f64, |m, i| m.max(contacts[i].position.norm()));
    let lever = if lever > 0.0 { lever } else { 1.0 };

    let mut t = Tableau {
        a: [[0.0; COLS]; ROWS],
        rhs: [0.0; ROWS],
        cost: [0.0; COLS],
        value: 0.0,
        basis: [NONE; ROWS],
        rows: EQUALITIES + n,
        cols: EDGES * n + 1 + n,
    };
    let edge = |i: usize, j: usize| frame[i].0 * EDGE_COS[j] + frame[i].1 * EDGE_SIN[j];
    for (i, c) in contacts.iter().enumerate() {
        let weight = cap[i] / force_scale;
        for j in 0..EDGES {
            let k = EDGES * i + j;
            let e = edge(i, j);
            let torque = c.position.cross(&e) / lever;
            for r in 0..3 {
                t.a[r][k] = flush(weight * e[r]);
                t.a[3 + r][k] = flush(weight * torque[r]);
            }
            t.a[EQUALITIES + i][k] = 1.0;
        }
    }
    // The load multiple σ = s · |scaled load| has the unit column −load / |load|.
    let s_col = EDGES * n;
    let mut load = [0.0; EQUALITIES];
    for r in 0..3 {
        load[r] = load_force[r] / force_scale;
        load[3 + r] = load_torque[r] / (force_scale * lever);
    }
    let load_norm = load.iter().map(|x| x * x).sum::<f64>().sqrt();
    for (row, l) in t.a.iter_mut().zip(&load) {
        row[s_col] = flush(-l / load_norm);
    }
    for i in 0..n {
        t.a[EQUALITIES + i][s_col + 1 + i] = 1.0;
        t.rhs[EQUALITIES + i] = 1.0;
        t.basis[EQUALITIES + i] = s_col + 1 + i;
    }
    t.cost[s_col] = -1.0;

    // Phase I is trivial (λ = 0, σ = 0 is feasible and every equality's
    // right-hand side is 0): pivot each equality row on its largest entry,
    // which keeps every right-hand side, or drop it if it is all zero (a
    // redundant row, say a torque the contacts cannot produce nor the load
    // asks for).
    for r in 0..EQUALITIES {
        let mut best = NONE;
        let mut best_abs = TOL;
        for k in 0..=s_col {
            if t.a[r][k].abs() > best_abs {
                best_abs = t.a[r][k].abs();
                best = k;
            }
        }
        if best == NONE {
            t.a[r] = [0.0; COLS];
        } else {
            t.pivot(r, best);
        }
    }

    // Phase II: maximise σ, by Bland's rule.
    let mut pivots = 0;
    while pivots < MAX_PIVOTS {
        let Some(k) = (0..t.cols).find(|&k| t.cost[k] < -TOL) else { break };
        let eligible = |r: usize| t.basis[r] != NONE && t.a[r][k] > TOL;
        let ratio = |r: usize| t.rhs[r].max(0.0) / t.a[r][k];
        let Some(min) = (0..t.rows).filter(|&r| eligible(r)).map(ratio).reduce(f64::min) else {
            // Unbounded: impossible with a non-zero load (the λ are bounded),
            // short of rounding; keep what was reached.
            break;
        };
        // Of the rows at the minimum ratio, the lowest basic column leaves.
        let Some(leave) = (0..t.rows).filter(|&r| eligible(r) && ratio(r) <= min + TOL).min_by_key(|&r| t.basis[r])
        else {
            break;
        };
        t.pivot(leave, k);
        pivots += 1;
    }

    let mut solution = none(if t.value > 0.0 { t.value / load_norm } else { 0.0 });
    solution.pivots = pivots;
    if solution.capacity > 0.0 {
        for r in 0..t.rows {
            let k = t.basis[r];
            if k < s_col {
                let (i, j) = (k / EDGES, k % EDGES);
                solution.tangential[i] += edge(i, j) * (t.rhs[r].max(0.0) * cap[i]);
            }
        }
    }
    solution
}

/// The unit projection of `v` onto the plane normal to `normal` (unit), if
/// it has a direction.
fn tangent(normal: &Vector3<f64>, v: &Vector3<f64>) -> Option<Vector3<f64>> {
    let p = v - normal * normal.dot(v);
    let length = p.norm();
    (length > DIRECTION_TOL * v.norm() && length > 0.0).then(|| p / length)
}

/// Zero below the tableau's tolerance.
fn flush(x: f64) -> f64 {
    if x.abs() < TOL { 0.0 } else { x }
}

/// A dense simplex tableau: `a · x = rhs` with `x ≥ 0`, and the objective
/// row `z + cost · x = value` (so a negative cost improves `z`).
struct Tableau {
    a: [[f64; COLS]; ROWS],
    rhs: [f64; ROWS],
    cost: [f64; COLS],
    value: f64,
    /// Each row's basic column, [`NONE`] for a dropped row.
    basis: [usize; ROWS],
    rows: usize,
    cols: usize,
}

impl Tableau {
    /// Makes column `k` basic in row `r`.
    fn pivot(&mut self, r: usize, k: usize) {
        let p = self.a[r][k];
        let cols = self.cols;
        for x in &mut self.a[r][..cols] {
            *x = flush(*x / p);
        }
        self.a[r][k] = 1.0;
        self.rhs[r] = flush(self.rhs[r] / p);
        let row = self.a[r];
        let b = self.rhs[r];
        for i in 0..self.rows {
            let f = self.a[i][k];
            if i == r || f == 0.0 {
                continue;
            }
            for (x, y) in self.a[i][..cols].iter_mut().zip(&row) {
                *x = flush(*x - f * y);
            }
            self.a[i][k] = 0.0;
            self.rhs[i] = flush(self.rhs[i] - f * b);
        }
        let f = self.cost[k];
        if f != 0.0 {
            for (x, y) in self.cost[..cols].iter_mut().zip(&row) {
                *x = flush(*x - f * y);
            }
            self.cost[k] = 0.0;
            self.value -= f * b;
        }
        self.basis[r] = k;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Rng;
    use std::{
        alloc::{GlobalAlloc, Layout, System},
        cell::Cell,
    };

    const R: f64 = 0.025;

    fn contact(position: [f64; 3], normal: [f64; 3], normal_force: f64, friction: f64) -> PointContact {
        PointContact { position: Vector3::from(position), normal: Vector3::from(normal), normal_force, friction }
    }

    /// Two pads across y at y = ∓R, squeezing with `force`.
    fn pads(force: f64, mu: f64) -> [PointContact; 2] {
        [contact([0.0, -R, 0.0], [0.0, 1.0, 0.0], force, mu), contact([0.0, R, 0.0], [0.0, -1.0, 0.0], force, mu)]
    }

    /// A contact on a vertical cylinder of radius R at `azimuth` from +x, at
    /// the centre's height, pressing towards the axis.
    fn around(azimuth: f64, force: f64, mu: f64) -> PointContact {
        let (s, c) = azimuth.sin_cos();
        contact([R * c, R * s, 0.0], [-c, -s, 0.0], force, mu)
    }

    fn held(contacts: &[PointContact], force: Vector3<f64>, torque: Vector3<f64>) -> f64 {
        friction_capacity(contacts, &force, &torque)
    }

    fn assert_close(actual: f64, expected: f64, relative: f64) {
        assert!(
            (actual - expected).abs() <= relative * expected.abs(),
            "{actual} is not {expected} to {relative:e} relative"
        );
    }

    /// Checks the optimum's tangential forces: inside their cones, and
    /// balancing `s` times the load.
    fn assert_feasible(contacts: &[PointContact], force: &Vector3<f64>, torque: &Vector3<f64>) -> f64 {
        let solution = solve(contacts, force, torque);
        let s = solution.capacity;
        let t = &solution.tangential[..contacts.len().min(MAX_CONTACTS)];
        let mut sum = Vector3::zeros();
        let mut moment = Vector3::zeros();
        let mut scale = 0.0_f64;
        for (c, t) in contacts.iter().zip(t) {
            let limit = c.friction * c.normal_force;
            assert!(t.norm() <= limit * (1.0 + 1e-9) + 1e-12, "{} beyond μf = {limit}", t.norm());
            assert!(t.dot(&c.normal).abs() <= 1e-9 * limit + 1e-12, "not tangential");
            sum += t;
            moment += c.position.cross(t);
            scale = scale.max(limit);
        }
        assert!((sum - force * s).norm() <= 1e-9 * scale, "force {sum} is not {s} × {force}");
        assert!((moment - torque * s).norm() <= 1e-9 * scale, "torque {moment} is not {s} × {torque}");
        s
    }

    #[test]
    fn opposing_pads_hold_a_vertical_load() {
        let (f, mu) = (10.0, 0.5);
        let load = Vector3::new(0.0, 0.0, -3.0);
        let s = held(&pads(f, mu), load, Vector3::zeros());
        assert_close(s * load.norm(), 2.0 * mu * f, 1e-9);
        assert_feasible(&pads(f, mu), &load, &Vector3::zeros());
    }

    #[test]
    fn opposing_pads_hold_a_horizontal_load() {
        let (f, mu) = (10.0, 0.5);
        let along_x = Vector3::new(2.0, 0.0, 0.0);
        assert_close(held(&pads(f, mu), along_x, Vector3::zeros()) * 2.0, 2.0 * mu * f, 1e-9);
        // A diagonal of the tangent plane: at least the pyramid's worst case.
        let diagonal = Vector3::new(1.0, 0.0, -1.0).normalize();
        let s = held(&pads(f, mu), diagonal, Vector3::zeros());
        assert!(s >= 2.0 * mu * f * (std::f64::consts::PI / 8.0).cos() * (1.0 - 1e-12), "{s}");
        assert!(s <= 2.0 * mu * f * (1.0 + 1e-9), "{s}");
    }

    #[test]
    fn a_load_along_the_grip_axis_is_not_held_by_friction() {
        assert_eq!(held(&pads(10.0, 0.5), Vector3::new(0.0, 1.0, 0.0), Vector3::zeros()), 0.0);
    }

    #[test]
    fn three_fingers_around_a_cylinder_hold_a_vertical_load() {
        let (f, mu) = (5.0, 0.8);
        let third = 2.0 * std::f64::consts::PI / 3.0;
        let up = 0.5 * std::f64::consts::PI;
        let fingers = [around(up, f, mu), around(up + third, f, mu), around(up + 2.0 * third, f, mu)];
        let load = Vector3::new(0.0, 0.0, -1.0);
        assert_close(held(&fingers, load, Vector3::zeros()), 3.0 * mu * f, 1e-9);
        assert_feasible(&fingers, &load, &Vector3::zeros());
    }

    #[test]
    fn y_grasp_obeys_the_moment_balance() {
        // Fingers 1 and 2 at ±α from +y (α = atan ½ ≈ 26.6°), the thumb at
        // −y. A vertical load is held by vertical forces τ_i ≤ μ f_i whose
        // moments about the centre cancel, Σ τ_i r_i,xy = 0: by x, τ_1 = τ_2
        // = τ; by y, τ_3 = 2τ cos α. So the capacity is 2τ (1 + cos α) with
        // τ = min(μ f, μ f_3 / (2 cos α)).
        let (f, mu) = (4.0, 0.6);
        let alpha = 0.5_f64.atan();
        let up = 0.5 * std::f64::consts::PI;
        for f3 in [2.0 * f * alpha.cos(), f, 3.0 * f] {
            let fingers = [around(up - alpha, f, mu), around(up + alpha, f, mu), around(-up, f3, mu)];
            let tau = (mu * f).min(mu * f3 / (2.0 * alpha.cos()));
            let expected = 2.0 * tau * (1.0 + alpha.cos());
            let load = Vector3::new(0.0, 0.0, -1.0);
            assert_close(held(&fingers, load, Vector3::zeros()), expected, 1e-9);
            assert_feasible(&fingers, &load, &Vector3::zeros());
        }
        // The balanced squeeze holds μ (2f + 2f cos α).
        let f3 = 2.0 * f * alpha.cos();
        let fingers = [around(up - alpha, f, mu), around(up + alpha, f, mu), around(-up, f3, mu)];
        assert_close(held(&fingers, -Vector3::z(), Vector3::zeros()), mu * (2.0 * f + f3), 1e-9);
    }

    #[test]
    fn a_torque_the_contacts_cannot_produce_is_not_held() {
        // Point contacts on the grip axis have no lever about it.
        let about_axis = Vector3::new(0.0, 0.05, 0.0);
        assert_eq!(held(&pads(10.0, 0.5), Vector3::zeros(), about_axis), 0.0);
        assert_eq!(held(&pads(10.0, 0.5), Vector3::new(0.0, 0.0, -1.0), about_axis), 0.0);
        // Contacts at the centre have no lever at all.
        let centred = [contact([0.0; 3], [0.0, 1.0, 0.0], 10.0, 0.5), contact([0.0; 3], [0.0, -1.0, 0.0], 10.0, 0.5)];
        assert_eq!(held(&centred, Vector3::zeros(), Vector3::new(0.01, 0.0, 0.0)), 0.0);
        // But a torque about x they can: opposite vertical forces, 2 R μ f.
        let about_x = Vector3::new(1.0, 0.0, 0.0);
        assert_close(held(&pads(10.0, 0.5), Vector3::zeros(), about_x), 2.0 * R * 0.5 * 10.0, 1e-9);
    }

    #[test]
    fn without_squeeze_or_friction_nothing_is_held() {
        let load = Vector3::new(0.0, 0.0, -1.0);
        assert_eq!(held(&pads(0.0, 0.5), load, Vector3::zeros()), 0.0);
        assert_eq!(held(&pads(10.0, 0.0), load, Vector3::zeros()), 0.0);
        assert_eq!(held(&[], load, Vector3::zeros()), 0.0);
    }

    #[test]
    fn a_zero_load_is_held_at_any_multiple() {
        assert_eq!(held(&pads(10.0, 0.5), Vector3::zeros(), Vector3::zeros()), f64::INFINITY);
        assert_eq!(held(&pads(0.0, 0.5), Vector3::zeros(), Vector3::zeros()), f64::INFINITY);
        assert!(held(&pads(10.0, 0.5), Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros()).is_nan());
    }

    #[test]
    fn the_pyramid_lies_between_its_cone_and_cos_22_5_of_it() {
        // Vertical load with a torque about z: each pad needs a vertical
        // s/2 and a horizontal s T / (2R), so the cone holds
        // s = 2μf / √(1 + (T/R)²); the pyramid's edges are not along it.
        let (f, mu) = (10.0, 0.5);
        for t in [0.3 * R, R, 2.5 * R] {
            let load = (Vector3::new(0.0, 0.0, 1.0), Vector3::new(0.0, 0.0, t));
            let cone = 2.0 * mu * f / (1.0 + (t / R).powi(2)).sqrt();
            let s = assert_feasible(&pads(f, mu), &load.0, &load.1);
            assert!(s <= cone * (1.0 + 1e-9) && s >= cone * (std::f64::consts::PI / 8.0).cos() * (1.0 - 1e-9), "{s}");
        }
    }

    #[test]
    fn only_the_first_max_contacts_count() {
        let mut fingers = [around(0.0, 5.0, 0.5); MAX_CONTACTS + 1];
        for (i, c) in fingers.iter_mut().enumerate() {
            *c = around(i as f64 * 2.0 * std::f64::consts::PI / MAX_CONTACTS as f64, 5.0, 0.5);
        }
        let load = Vector3::new(0.0, 0.0, -1.0);
        assert_close(held(&fingers, load, Vector3::zeros()), MAX_CONTACTS as f64 * 0.5 * 5.0, 1e-9);
        assert_eq!(held(&fingers, load, Vector3::zeros()), held(&fingers[..MAX_CONTACTS], load, Vector3::zeros()));
    }

    /// Random grasps and loads, contacts anywhere around the centre.
    fn random_case(rng: &mut Rng) -> ([PointContact; MAX_CONTACTS], usize, Vector3<f64>, Vector3<f64>) {
        let mut v = |scale: f64| Vector3::new(rng.normal(), rng.normal(), rng.normal()) * scale;
        let mut contacts = [contact([0.0; 3], [0.0, 0.0, 1.0], 0.0, 0.0); MAX_CONTACTS];
        for c in &mut contacts {
            let position = v(0.03);
            let normal = (-position + v(0.01)).normalize();
            *c = PointContact {
                position,
                normal,
                normal_force: 1.0 + 9.0 * v(1.0).x.abs(),
                friction: 0.2 + v(0.2).x.abs(),
            };
        }
        let n = 2 + (v(1.0).x.abs() * 10.0) as usize % (MAX_CONTACTS - 1);
        (contacts, n, v(5.0), v(0.1))
    }

    #[test]
    fn random_grasps_give_balancing_forces_that_scale_with_the_squeeze() {
        let mut rng = Rng::new(7);
        let mut positive = 0;
        let mut most_pivots = 0;
        for _ in 0..500 {
            let (mut contacts, n, force, torque) = random_case(&mut rng);
            let s = assert_feasible(&contacts[..n], &force, &torque);
            assert!(s.is_finite() && s >= 0.0);
            positive += usize::from(s > 0.0);
            most_pivots = most_pivots.max(solve(&contacts[..n], &force, &torque).pivots);
            // The optimum does not depend on the contacts' order (the pivots do).
            let mut reversed = contacts;
            reversed[..n].reverse();
            let r = held(&reversed[..n], force, torque);
            assert!((r - s).abs() <= 1e-9 * s.max(1e-3), "{r} reversed, {s} in order");
            // Twice the squeeze, twice the capacity.
            for c in &mut contacts {
                c.normal_force *= 2.0;
            }
            assert_close(held(&contacts[..n], force, torque), 2.0 * s, 1e-9);
        }
        assert!(positive > 100, "{positive} of 500 hold something");
        assert!(most_pivots < MAX_PIVOTS / 10, "{most_pivots} pivots");
        println!("{positive} of 500 random grasps hold something, at most {most_pivots} pivots");
    }

    thread_local! {
        static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    }

    /// The system allocator, counting each thread's allocations.
    struct Counting;

    // SAFETY: every call is forwarded unchanged to the system allocator; the
    // counter is a const-initialised thread-local cell, which allocates nothing.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: the caller's contract for `alloc` is `System`'s.
            unsafe { System.alloc(layout) }
        }

        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: `ptr` was allocated by this allocator, that is by `System`.
            unsafe { System.realloc(ptr, layout, new_size) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: `ptr` was allocated by this allocator, that is by `System`.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    #[global_allocator]
    static ALLOCATOR: Counting = Counting;

    #[test]
    fn a_call_allocates_nothing() {
        let mut rng = Rng::new(3);
        let cases: Vec<_> = (0..50).map(|_| random_case(&mut rng)).collect();
        let before = ALLOCATIONS.with(Cell::get);
        let mut sum = 0.0;
        for (contacts, n, force, torque) in &cases {
            sum += held(&contacts[..*n], *force, *torque);
        }
        sum += held(&pads(10.0, 0.5), Vector3::new(0.0, 0.0, -1.0), Vector3::zeros());
        assert_eq!(ALLOCATIONS.with(Cell::get), before);
        assert!(sum.is_finite());
    }
}
