//! An arm's kinematic chain from a URDF file: a small, careful reader of
//! the parts of URDF a serial arm needs (`<link name>`, `<joint name type>`
//! with `<parent link>`, `<child link>`, `<origin xyz rpy>`, `<axis xyz>`,
//! `<limit lower upper velocity>`), on `roxmltree` (no DTD, no entities).
//!
//! The chain runs from a base link to a tool link through `revolute` and
//! `fixed` joints; every other branch (a gripper's finger joints, say) is
//! ignored. Refused, with the URDF's `file:line`: a malformed file, a link
//! or joint named twice, a joint naming a link that is not declared, a link
//! with two parents (a loop), a chain that does not reach the base, and a
//! `prismatic`, `continuous`, `floating` or `planar` joint on the chain (the
//! common Cartesian velocity interface drives revolute joints with limits).
//!
//! A revolute joint's axis is turned onto z in its origin (so the chain is
//! "origin, then a turn about z", [`Arm::from_chain`]); for axes along z,
//! as in most arm URDFs, each joint frame is its child link's frame.

use std::collections::HashMap;

#[cfg(test)]
use nalgebra::Unit;
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::kinematics::{Arm, DhJoint};

/// One revolute joint of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainJoint {
    /// The joint's name.
    pub name: String,
    /// Its frame in the previous joint's frame (or the base link's), with
    /// the fixed joints between them folded in, its axis turned onto z.
    pub origin: Isometry3<f64>,
    /// Lower position limit, rad.
    pub min: f64,
    /// Upper position limit, rad.
    pub max: f64,
    /// Speed limit, rad/s.
    pub max_speed: f64,
    /// The line of its `<joint>` element.
    pub line: u32,
}

/// The chain from a base link to a tool link.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfChain {
    /// The revolute joints from the base outwards.
    pub joints: Vec<ChainJoint>,
    /// The flange link's frame in the last joint's frame.
    pub flange: Isometry3<f64>,
    /// The tool link's frame in the flange link's frame.
    pub tool: Isometry3<f64>,
}

impl UrdfChain {
    /// Reads the chain of `text` (the URDF file `file`, named in errors)
    /// from `base_link` through `flange_link` to `tool_link`. Errors read
    /// `file:line: what`.
    pub fn parse(text: &str, file: &str, base_link: &str, flange_link: &str, tool_link: &str) -> Result<Self, String> {
        let doc = roxmltree::Document::parse(text).map_err(|e| {
            let p = e.pos();
            format!("{file}:{}: not a URDF file this reader accepts: {e}", p.row)
        })?;
        let line = |n: roxmltree::Node<'_, '_>| doc.text_pos_at(n.range().start).row;
        let err = |n: roxmltree::Node<'_, '_>, m: String| format!("{file}:{}: {m}", line(n));
        let root = doc.root_element();
        if !root.has_tag_name("robot") {
            return Err(err(root, format!("the root element is <{}>, not <robot>", root.tag_name().name())));
        }
        let mut links: HashMap<&str, roxmltree::Node<'_, '_>> = HashMap::new();
        for l in root.children().filter(|n| n.has_tag_name("link")) {
            let name = l.attribute("name").ok_or_else(|| err(l, "a <link> without a name".into()))?;
            if let Some(first) = links.insert(name, l) {
                return Err(err(l, format!("link `{name}` is declared twice (first at line {})", line(first))));
            }
        }
        // Each link's parent joint.
        let mut parent_of: HashMap<&str, roxmltree::Node<'_, '_>> = HashMap::new();
        let mut joint_names: HashMap<&str, u32> = HashMap::new();
        for j in root.children().filter(|n| n.has_tag_name("joint")) {
            let name = j.attribute("name").ok_or_else(|| err(j, "a <joint> without a name".into()))?;
            if let Some(first) = joint_names.insert(name, line(j)) {
                return Err(err(j, format!("joint `{name}` is declared twice (first at line {first})")));
            }
            let link_of = |tag: &str| -> Result<&str, String> {
                let n = j
                    .children()
                    .find(|c| c.has_tag_name(tag))
                    .ok_or_else(|| err(j, format!("joint `{name}` has no <{tag}>")))?;
                let l = n.attribute("link").ok_or_else(|| err(n, format!("joint `{name}`'s <{tag}> names no link")))?;
                if !links.contains_key(l) {
                    return Err(err(n, format!("joint `{name}`'s {tag} link `{l}` is not declared")));
                }
                Ok(l)
            };
            let (_, child) = (link_of("parent")?, link_of("child")?);
            if let Some(other) = parent_of.insert(child, j) {
                return Err(err(
                    j,
                    format!(
                        "link `{child}` is the child of two joints (`{}` at line {} and `{name}`): a loop",
                        other.attribute("name").unwrap_or("?"),
                        line(other)
                    ),
                ));
            }
        }
        for l in [base_link, flange_link, tool_link] {
            if !links.contains_key(l) {
                return Err(format!("{file}:{}: the URDF declares no link `{l}`", line(root)));
            }
        }
        // Walk up from the tool to the base.
        let mut path = Vec::new();
        let mut at = tool_link;
        while at != base_link {
            let Some(&j) = parent_of.get(at) else {
                return Err(err(
                    links[at],
                    format!("link `{at}` has no parent joint: the chain does not reach `{base_link}`"),
                ));
            };
            if path.len() > parent_of.len() {
                return Err(err(
                    j,
                    format!("the chain from `{tool_link}` loops at joint `{}`", j.attribute("name").unwrap_or("?")),
                ));
            }
            path.push((at, j));
            at = j.children().find(|c| c.has_tag_name("parent")).and_then(|p| p.attribute("link")).unwrap_or("");
        }
        path.reverse();
        if !path.iter().any(|(l, _)| *l == flange_link) && flange_link != base_link {
            return Err(format!(
                "{file}:{}: link `{flange_link}` is not on the chain from `{base_link}` to `{tool_link}`",
                line(root)
            ));
        }
        let mut joints = Vec::new();
        let mut pending = Isometry3::identity();
        let mut flange = None;
        for (child, j) in path {
            let name = j.attribute("name").unwrap_or("?");
            let origin = origin_of(j, &err)?;
            match j.attribute("type") {
                Some("fixed") => pending *= origin,
                Some("revolute") => {
                    if flange.is_some() {
                        return Err(err(j, format!("revolute joint `{name}` lies beyond the flange `{flange_link}`")));
                    }
                    let axis = vector_of(j, "axis", "xyz", [1.0, 0.0, 0.0], &err)?;
                    let norm = Vector3::from(axis).norm();
                    if norm <= 1e-9 {
                        return Err(err(j, format!("joint `{name}` has a zero axis")));
                    }
                    let axis = Vector3::from(axis) / norm;
                    // The turn that brings z onto the axis (the identity for z itself).
                    let onto = if (axis - Vector3::z()).norm() < 1e-15 {
                        UnitQuaternion::identity()
                    } else {
                        UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                        })
                    };
                    let turned = Isometry3::from_parts(Translation3::identity(), onto);
                    let limit = j
                        .children()
                        .find(|c| c.has_tag_name("limit"))
                        .ok_or_else(|| err(j, format!("revolute joint `{name}` has no <limit>")))?;
                    let number = |a: &str| -> Result<f64, String> {
                        let v = limit
                            .attribute(a)
                            .ok_or_else(|| err(limit, format!("joint `{name}`'s <limit> has no {a}")))?;
                        v.trim().parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                            err(limit, format!("joint `{name}`'s limit {a} `{v}` is not a finite number"))
                        })
                    };
                    let (min, max, max_speed) = (number("lower")?, number("upper")?, number("velocity")?);
                    if min >= max || max_speed <= 0.0 {
                        return Err(err(limit, format!("joint `{name}`'s limits need lower < upper and velocity > 0")));
                    }
                    joints.push(ChainJoint {
                        name: name.to_owned(),
                        origin: pending * origin * turned,
                        min,
                        max,
                        max_speed,
                        line: line(j),
                    });
                    pending = turned.inverse();
                }
                Some(kind @ ("prismatic" | "continuous" | "floating" | "planar")) => {
                    return Err(err(
                        j,
                        format!(
                            "joint `{name}` on the chain from `{base_link}` to `{tool_link}` is {kind}: only revolute (with limits) and fixed joints can be on it"
                        ),
                    ));
                }
                other => return Err(err(j, format!("joint `{name}` has an unknown type {other:?}"))),
            }
            if child == flange_link {
                flange = Some(pending);
                pending = Isometry3::identity();
            }
        }
        let flange = flange.unwrap_or(Isometry3::identity());
        if joints.is_empty() {
            return Err(format!("{file}:{}: no revolute joint between `{base_link}` and `{tool_link}`", line(root)));
        }
        Ok(UrdfChain { joints, flange, tool: pending })
    }

    /// The arm of this chain, with `N` joints (an error otherwise), placed
    /// at `base` with `tool` on the flange.
    pub fn arm<const N: usize>(&self, base: Isometry3<f64>, tool: Isometry3<f64>) -> Result<Arm<N>, String> {
        if self.joints.len() != N {
            return Err(format!("the URDF chain has {} revolute joints, the arm {N}", self.joints.len()));
        }
        let origins = std::array::from_fn(|i| self.joints[i].origin);
        let limits = std::array::from_fn(|i| {
            let j = &self.joints[i];
            DhJoint { d: 0.0, a: 0.0, alpha: 0.0, theta_offset: 0.0, min: j.min, max: j.max, max_speed: j.max_speed }
        });
        Ok(Arm::from_chain(origins, limits, self.flange, base, tool))
    }
}

/// Three numbers of attribute `attr` of the child `tag` of `j`, or `default`.
fn vector_of(
    j: roxmltree::Node<'_, '_>,
    tag: &str,
    attr: &str,
    default: [f64; 3],
    err: &impl Fn(roxmltree::Node<'_, '_>, String) -> String,
) -> Result<[f64; 3], String> {
    let Some(n) = j.children().find(|c| c.has_tag_name(tag)) else { return Ok(default) };
    let Some(text) = n.attribute(attr) else { return Ok(default) };
    let v: Vec<f64> = text.split_whitespace().filter_map(|t| t.parse::<f64>().ok()).filter(|x| x.is_finite()).collect();
    if v.len() != 3 || text.split_whitespace().count() != 3 {
        return Err(err(n, format!("<{tag} {attr}=\"{text}\"> is not three finite numbers")));
    }
    Ok([v[0], v[1], v[2]])
}

/// A joint's `<origin xyz rpy>` (URDF: R = Rz(yaw) Ry(pitch) Rx(roll)).
fn origin_of(
    j: roxmltree::Node<'_, '_>,
    err: &impl Fn(roxmltree::Node<'_, '_>, String) -> String,
) -> Result<Isometry3<f64>, String> {
    let xyz = vector_of(j, "origin", "xyz", [0.0; 3], err)?;
    let [r, p, y] = vector_of(j, "origin", "rpy", [0.0; 3], err)?;
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(r, p, y));
    Ok(Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-joint arm with a flange, a tool and a finger on a prismatic joint.
    fn urdf(joint2: &str) -> String {
        format!(
            r#"<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="flange"/>
  <link name="tcp"/>
  <link name="finger"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="10"/>
  </joint>
  {joint2}
  <joint name="j3" type="fixed">
    <parent link="l2"/><child link="flange"/><origin xyz="0 0 0.1"/>
  </joint>
  <joint name="j4" type="fixed">
    <parent link="flange"/><child link="tcp"/><origin xyz="0 0 0.05" rpy="0 0 -0.785"/>
  </joint>
  <joint name="finger_joint" type="prismatic">
    <parent link="flange"/><child link="finger"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" velocity="0.1" effort="10"/>
  </joint>
</robot>"#
        )
    }

    const J2: &str = r#"<joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="2" effort="10"/>
  </joint>"#;

    fn parse(text: &str) -> Result<UrdfChain, String> {
        UrdfChain::parse(text, "two.urdf", "base", "flange", "tcp")
    }

    /// The chain by its definition: each origin, then the turn about the
    /// joint's own axis, the fixed joints after.
    #[test]
    fn the_chain_is_the_product_of_origins_and_turns_about_the_axes() {
        let c = parse(&urdf(J2)).unwrap();
        assert_eq!(c.joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>(), ["j1", "j2"]);
        assert_eq!((c.joints[1].min, c.joints[1].max, c.joints[1].max_speed), (-1.0, 1.0, 2.0));
        let arm: Arm<2> = c.arm(Isometry3::identity(), Isometry3::identity()).unwrap();
        let mut rng = crate::Rng::new(5);
        for _ in 0..100 {
            let q = [4.0 * rng.uniform() - 2.0, 2.0 * rng.uniform() - 1.0];
            let rot = |axis: Vector3<f64>, a: f64| {
                Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), a),
                )
            };
            let o2 = Isometry3::from_parts(
                Translation3::new(0.2, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
            );
            let flange = Isometry3::translation(0.0, 0.0, 0.3)
                * rot(Vector3::z(), q[0])
                * o2
                * rot(Vector3::y(), q[1])
                * Isometry3::translation(0.0, 0.0, 0.1);
            let tcp = flange
                * Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, 0.05),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, -0.785),
                );
            let got = arm.flange_in_base(&q);
            assert!((got.translation.vector - flange.translation.vector).norm() < 1e-12);
            assert!(got.rotation.angle_to(&flange.rotation) < 1e-12);
            let t = arm.frames(&q)[1] * c.tool;
            assert!((t.translation.vector - tcp.translation.vector).norm() < 1e-12);
            assert!(t.rotation.angle_to(&tcp.rotation) < 1e-12);
        }
    }

    fn refused(text: &str, line: u32, needle: &str) {
        let e = parse(text).unwrap_err();
        assert!(e.starts_with(&format!("two.urdf:{line}: ")), "{e}");
        assert!(e.contains(needle), "{e}");
    }

    fn line_of(text: &str, needle: &str) -> u32 {
        text.lines().position(|l| l.contains(needle)).unwrap() as u32 + 1
    }

    #[test]
    fn a_prismatic_or_continuous_joint_on_the_chain_is_refused_at_its_line() {
        for kind in ["prismatic", "continuous"] {
            let text = urdf(&J2.replace("type=\"revolute\"", &format!("type=\"{kind}\"")));
            refused(&text, line_of(&text, "name=\"j2\""), &format!("is {kind}"));
        }
    }

    #[test]
    fn a_missing_link_or_a_loop_is_refused_at_its_line() {
        let text = urdf(&J2.replace("<child link=\"l2\"/>", "<child link=\"l9\"/>"));
        refused(&text, line_of(&text, "l9"), "`l9` is not declared");
        let looped = urdf(&format!(
            "{J2}\n  <joint name=\"back\" type=\"fixed\">\n    <parent link=\"l2\"/><child link=\"l1\"/>\n  </joint>"
        ));
        refused(&looped, line_of(&looped, "name=\"back\""), "a loop");
        let text = urdf(J2).replace("<link name=\"l2\"/>", "");
        refused(&text, line_of(&text, "child link=\"l2\""), "`l2` is not declared");
        // Without j2, l2 hangs from nothing: the chain does not reach the base.
        let cut = urdf("");
        refused(&cut, line_of(&cut, "<link name=\"l2\"/>"), "has no parent joint");
    }

    #[test]
    fn a_broken_file_and_a_dtd_are_refused_with_a_line() {
        let e = parse("<robot>\n<link name=\"a\">\n</robot>").unwrap_err();
        assert!(e.starts_with("two.urdf:3: "), "{e}");
        let e = parse("<?xml version=\"1.0\"?>\n<!DOCTYPE r [<!ENTITY x \"y\">]>\n<robot/>").unwrap_err();
        assert!(e.starts_with("two.urdf:") && e.contains("DTD"), "{e}");
    }
}
