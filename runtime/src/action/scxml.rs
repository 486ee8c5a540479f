//! Export to W3C SCXML (null data model), so an action opens in existing
//! statechart tools, and the tool's model is the machine eima runs: the
//! action's own transitions and the implicit ones translation adds.
//!
//! # Mapping
//!
//! - Every state is an SCXML `<state>` (end states are `<final>`), in document
//!   order, its `id` the state's name; the document's `initial` is the
//!   action's initial state and its `name` the action's name.
//! - Every transition is an SCXML `<transition>` whose `event` names the
//!   conjunction of its properties (`success_and_grasp_stable`, see
//!   [`event_name`]): one event for "all of these hold", since SCXML's
//!   space-separated event lists mean "any of"; one token without dots,
//!   since SCXML matches dotted names by prefix.
//! - The implicit transitions are exported as translation adds them
//!   ([`AbstractMachine::gets_implicit`]), marked `eima:implicit="true"`:
//!   every working state without its own transition on `hardware_failure`
//!   alone gets `<transition event="hardware_failure" …>` before its own
//!   transitions, and one without its own on `timeout` alone gets
//!   `<transition event="timeout" …>` after them, both to the first failure
//!   end state. An action without a failure end state gets the one
//!   translation adds, `<final id="implicit_failure_end" eima:type="failure"
//!   eima:implicit="true"/>`, last ([`AbstractMachine::implicit_failure_end`]).
//!   The implicit timeout has no `eima:timeout`: its seconds are the
//!   manifest's default, which the export does not know (nor does it for a
//!   `<timeout/>` written without seconds).
//! - An SCXML processor takes, for an event, the first transition of the
//!   state in document order whose event matches; eima fires the first of a
//!   state's transitions whose properties all hold. With one event per
//!   conjunction and the transitions in eima's checking order, the event
//!   naming the properties of the transition eima fired selects that
//!   transition in the SCXML machine: a run replays as the events of its
//!   transitions. (A transition validation warns can never fire, an earlier
//!   one needing a subset of its properties, can still be taken by its
//!   event.) The SCXML machine keeps no time: `timeout` is an event like the
//!   others, sent by whoever drives it.
//! - The eima meaning is kept in attributes of the eima namespace
//!   ([`EIMA_NS`]): `eima:type`, `eima:movement`, `eima:hand_shape` on
//!   states, `eima:properties` (in document order), `eima:timeout` (seconds
//!   written in the action) and `eima:implicit` on transitions, and
//!   `eima:implicit` on an added failure end state. Trajectories, the object
//!   and obstacles have no SCXML counterpart and are left out.
//!
//! # Names
//!
//! The export writes names as they are, never mangled: validation accepts
//! for the action and its states only ASCII letters, digits, `_`, `-` and
//! `.`, starting with a letter or `_`. Every such name is an XML NCName, so
//! it is valid as a state's `id` (`xsd:ID`), in `initial` and `target`
//! (`xsd:IDREFS`) and as the document's `name` (`xsd:NMTOKEN`). Event names
//! are property names (lowercase ASCII and `_`) joined by `_and_`: valid
//! SCXML event descriptors, one token each.
//!
//! The action's name is held to the rule of state names, rather than
//! exported as a token with the original beside it, because it is an
//! identifier like them and should be one name everywhere: a mangled
//! `grasp_and_lift` for an action named `grasp and lift` would be the name
//! statechart tools show, which nobody wrote and which an action really
//! named `grasp_and_lift` has too. Validation refuses `grasp and lift` with
//! the fix: ``write `grasp_and_lift` ``.

use std::fmt::Write as _;

use super::model::{AbstractMachine, Property, Transition, gets_implicit_from};

/// The namespace of the eima attributes.
pub const EIMA_NS: &str = "https://eima.invalid/scxml/1";

/// `s` escaped for XML text and attribute values (`&`, `<`, `>`, `"`, `'`):
/// the runtime's one XML escape (plots' SVG is written by plotters).
fn escape_xml(s: &str) -> String {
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

/// The SCXML event that stands for a conjunction of properties: their names
/// in Table I's order (so `<grasp_stable/><success/>` and
/// `<success/><grasp_stable/>` are one event), joined by `_and_`.
fn conjunction_event(properties: impl IntoIterator<Item = Property>) -> String {
    let mut props: Vec<Property> = properties.into_iter().collect();
    props.sort();
    props.iter().map(|p| p.name()).collect::<Vec<_>>().join("_and_")
}

/// The SCXML event that stands for a transition's conjunction of
/// properties (see [`conjunction_event`]).
pub fn event_name(t: &Transition) -> String {
    conjunction_event(t.properties.iter().map(|p| p.property))
}

/// Writes one implicit transition on `property` alone to `target`.
fn implicit_transition(out: &mut String, property: Property, target: &str) {
    let _ = writeln!(
        out,
        "    <transition event=\"{}\" target=\"{}\" eima:properties=\"{}\" eima:implicit=\"true\"/>",
        conjunction_event([property]),
        escape_xml(target),
        property.name()
    );
}

/// The machine as an SCXML document, with the implicit transitions.
pub fn to_scxml(m: &AbstractMachine) -> String {
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = write!(
        out,
        "<scxml xmlns=\"http://www.w3.org/2005/07/scxml\" xmlns:eima=\"{EIMA_NS}\" version=\"1.0\" datamodel=\"null\" initial=\"{}\"",
        escape_xml(&m.states[m.initial].name)
    );
    if let Some(name) = &m.name {
        let _ = write!(out, " name=\"{}\"", escape_xml(name));
    }
    out.push_str(">\n");
    let failure = m.implicit_failure_end();
    let outgoing_of = m.outgoing_by_state();
    for (s, outgoing) in m.states.iter().zip(&outgoing_of) {
        let tag = if s.ty.is_end() { "final" } else { "state" };
        let _ = write!(out, "  <{tag} id=\"{}\" eima:type=\"{}\"", escape_xml(&s.name), s.ty.name());
        if let Some(mv) = s.movement {
            let _ = write!(out, " eima:movement=\"{}\"", mv.name());
        }
        if let Some(h) = &s.hand_shape {
            let _ = write!(out, " eima:hand_shape=\"{}\"", escape_xml(h));
        }
        let hardware_failure = gets_implicit_from(s, outgoing, Property::HardwareFailure);
        let timeout = gets_implicit_from(s, outgoing, Property::Timeout);
        if outgoing.is_empty() && !hardware_failure && !timeout {
            out.push_str("/>\n");
            continue;
        }
        out.push_str(">\n");
        if hardware_failure {
            implicit_transition(&mut out, Property::HardwareFailure, &failure.name);
        }
        for t in outgoing {
            let props: Vec<&str> = t.properties.iter().map(|p| p.property.name()).collect();
            let _ = write!(
                out,
                "    <transition event=\"{}\" target=\"{}\" eima:properties=\"{}\"",
                escape_xml(&event_name(t)),
                escape_xml(&m.states[t.destination].name),
                props.join(" ")
            );
            if let Some(secs) = t.properties.iter().find(|p| p.property == Property::Timeout).and_then(|p| p.seconds) {
                let _ = write!(out, " eima:timeout=\"{secs}\"");
            }
            out.push_str("/>\n");
        }
        if timeout {
            implicit_transition(&mut out, Property::Timeout, &failure.name);
        }
        let _ = writeln!(out, "  </{tag}>");
    }
    if failure.added {
        let _ = writeln!(
            out,
            "  <final id=\"{}\" eima:type=\"{}\" eima:implicit=\"true\"/>",
            escape_xml(&failure.name),
            super::model::StateType::Failure.name()
        );
    }
    out.push_str("</scxml>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every conjunction of properties has its own event name, and each is
    /// one SCXML event descriptor token (the XSD's `(\i|\d|\-)+` without the
    /// dots that would make one event a prefix of another).
    #[test]
    fn every_conjunction_has_its_own_token() {
        let mut seen = std::collections::HashSet::new();
        for mask in 1u32..(1 << Property::ALL.len()) {
            let props = Property::ALL.iter().enumerate().filter(|(i, _)| mask & (1 << i) != 0).map(|(_, p)| *p);
            let event = conjunction_event(props);
            assert!(event.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'), "{event}");
            assert!(seen.insert(event.clone()), "two conjunctions are both `{event}`");
        }
    }
}
