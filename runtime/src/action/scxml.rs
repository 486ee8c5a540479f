//! Export to W3C SCXML (null data model), so an action opens in existing
//! statechart tools.
//!
//! Mapping: every state is an SCXML `<state>` (end states are `<final>`);
//! every transition is an SCXML `<transition>` whose `event` names the
//! conjunction of its properties (`success_and_grasp_stable`: one event for
//! "all of these hold", since SCXML's space-separated event lists mean "any
//! of"; one token without dots, since SCXML matches dotted names by prefix). The eima meaning is kept in attributes of the eima namespace:
//! `eima:type`, `eima:movement`, `eima:hand_shape` on states,
//! `eima:properties` and `eima:timeout` on transitions. Trajectories, the
//! object and obstacles have no SCXML counterpart and are left out.

use std::fmt::Write as _;

use super::model::{AbstractMachine, Property, Transition};

/// The namespace of the eima attributes.
pub const EIMA_NS: &str = "https://eima.invalid/scxml/1";

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// The SCXML event that stands for a transition's conjunction of
/// properties: their names in Table I's order (so `<grasp_stable/><success/>`
/// and `<success/><grasp_stable/>` are one event), joined by `_and_`.
pub fn event_name(t: &Transition) -> String {
    let mut props: Vec<Property> = t.properties.iter().map(|p| p.property).collect();
    props.sort();
    props.iter().map(|p| p.name()).collect::<Vec<_>>().join("_and_")
}

/// The machine as an SCXML document.
pub fn to_scxml(m: &AbstractMachine) -> String {
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = write!(
        out,
        "<scxml xmlns=\"http://www.w3.org/2005/07/scxml\" xmlns:eima=\"{EIMA_NS}\" version=\"1.0\" datamodel=\"null\" initial=\"{}\"",
        escape(&m.states[m.initial].name)
    );
    if let Some(name) = &m.name {
        let _ = write!(out, " name=\"{}\"", escape(name));
    }
    out.push_str(">\n");
    let mut outgoing_of: Vec<Vec<&Transition>> = vec![Vec::new(); m.states.len()];
    for t in &m.transitions {
        outgoing_of[t.origin].push(t);
    }
    for (s, outgoing) in m.states.iter().zip(&outgoing_of) {
        let tag = if s.ty.is_end() { "final" } else { "state" };
        let _ = write!(out, "  <{tag} id=\"{}\" eima:type=\"{}\"", escape(&s.name), s.ty.name());
        if let Some(mv) = s.movement {
            let _ = write!(out, " eima:movement=\"{}\"", mv.name());
        }
        if let Some(h) = &s.hand_shape {
            let _ = write!(out, " eima:hand_shape=\"{}\"", escape(h));
        }
        if outgoing.is_empty() {
            out.push_str("/>\n");
            continue;
        }
        out.push_str(">\n");
        for t in outgoing {
            let props: Vec<&str> = t.properties.iter().map(|p| p.property.name()).collect();
            let _ = write!(
                out,
                "    <transition event=\"{}\" target=\"{}\" eima:properties=\"{}\"",
                escape(&event_name(t)),
                escape(&m.states[t.destination].name),
                props.join(" ")
            );
            if let Some(secs) = t.properties.iter().find(|p| p.property == Property::Timeout).and_then(|p| p.seconds) {
                let _ = write!(out, " eima:timeout=\"{secs}\"");
            }
            out.push_str("/>\n");
        }
        let _ = writeln!(out, "  </{tag}>");
    }
    out.push_str("</scxml>\n");
    out
}
