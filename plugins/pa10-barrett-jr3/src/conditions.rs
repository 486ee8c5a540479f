//! The platform's transition conditions, from its own sensors only: the
//! Barrett's strain gauges and fingertip arrays, and the JR3. Each looks at
//! new samples only and is debounced over consecutive samples.

use eima_plugin_api::{
    AttrSpec, AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError, SensorFrame, TickContext,
    TransitionCondition,
};
use eima_sensing::{Debounce, PadReading, PatternReference, WEISS_6X13, WrenchWatch};

use crate::{
    hand::finger_forces,
    spec::{STRAIN_COUNTS_PER_NM, STRAIN_LEVER, STRAIN_ZERO, TACTILE_NOISE},
};

const CELLS: usize = WEISS_6X13.cells();
/// Cells at or below this many counts are unloaded (ten times the arrays' noise).
const THRESHOLD: f64 = 30.0;
/// How many times the arrays' own pattern noise a pattern change must exceed
/// beyond its limit (a light touch's pattern wavers with the noise alone).
const NOISE_MARGIN: f64 = 3.0;

fn checked(channels: &[ChannelSlot], i: usize, len: u32, name: &str) -> Result<ChannelSlot, PluginError> {
    match channels.get(i) {
        Some(s) if s.len == len => Ok(*s),
        _ => Err(PluginError::new(format!("{name} must have {len} values"))),
    }
}

/// The strain gauges' slot and the last stamp seen.
#[derive(Debug, Clone, Copy)]
struct Strain {
    slot: ChannelSlot,
    last: f64,
    contact_torque: f64,
}

impl Strain {
    /// Which fingers feel contact, if a new sample arrived.
    fn fresh(&mut self, frame: &SensorFrame<'_>) -> Option<[bool; 3]> {
        let stamp = frame.stamp(self.slot);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        self.last = stamp;
        let s = frame.read(self.slot);
        Some(
            [0, 1, 2].map(|i| s.get(i).is_some_and(|c| (c - STRAIN_ZERO) / STRAIN_COUNTS_PER_NM > self.contact_torque)),
        )
    }
}

fn strain_descriptor(id: &str, doc: &str) -> ComponentDescriptor {
    ComponentDescriptor::condition(id)
        .doc(doc)
        .requires("barrett.strain")
        .attribute(
            AttrSpec::number("contact_torque", "N·m")
                .doc("Strain that counts as contact (the gauges' noise is about 0.002 N·m).")
                .range(0.001, 1.0)
                .default_number(0.03),
        )
        .attribute(
            AttrSpec::number("samples", "")
                .doc("Consecutive samples that must agree.")
                .range(1.0, 100.0)
                .default_number(3.0),
        )
}

/// `finger_contact`: a finger's strain gauge feels something.
pub struct FingerContact {
    strain: Strain,
    samples: u32,
    debounce: Debounce,
    holds: bool,
}

/// `finger_contact_lost`: no finger's strain gauge feels anything.
pub struct FingerContactLost {
    strain: Strain,
    samples: u32,
    debounce: Debounce,
    holds: bool,
}

macro_rules! strain_condition {
    ($t:ty, $id:literal, $doc:literal, $test:expr) => {
        impl Component for $t {
            const ID: &'static str = $id;
            fn descriptor() -> ComponentDescriptor {
                strain_descriptor(Self::ID, $doc)
            }
        }
        impl TransitionCondition for $t {
            fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
                Ok(Self {
                    strain: Strain {
                        slot: checked(channels, 0, 3, "barrett.strain")?,
                        last: f64::NAN,
                        contact_torque: a.number("contact_torque")?,
                    },
                    samples: a.number("samples")? as u32,
                    debounce: Debounce::default(),
                    holds: false,
                })
            }
            fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
                self.debounce = Debounce::default();
                self.holds = false;
                Ok(())
            }
            fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
                if let Some(touch) = self.strain.fresh(frame) {
                    let test: fn(&[bool; 3]) -> bool = $test;
                    self.holds = self.debounce.update(test(&touch), self.samples);
                }
                Ok(self.holds)
            }
        }
    };
}

strain_condition!(
    FingerContact,
    "barrett.finger_contact",
    "Holds once a finger's strain gauge has felt contact for `samples` samples.",
    |t| t.iter().any(|x| *x)
);
strain_condition!(
    FingerContactLost,
    "barrett.finger_contact_lost",
    "Holds once no finger's strain gauge has felt contact for `samples` samples.",
    |t| !t.iter().any(|x| *x)
);

/// Whether the fingers in contact oppose each other across the object: F3
/// and at least one of F1, F2.
fn opposing(touch: &[bool; 3]) -> bool {
    touch[2] && (touch[0] || touch[1])
}

/// The three fingertip arrays.
#[derive(Debug, Clone, Copy)]
struct Tips {
    slots: [ChannelSlot; 3],
    last: f64,
}

impl Tips {
    fn new(channels: &[ChannelSlot], first: usize) -> Result<Self, PluginError> {
        let s = |k: usize| checked(channels, first + k, CELLS as u32, "a Barrett fingertip array (6 × 13)");
        Ok(Self { slots: [s(0)?, s(1)?, s(2)?], last: f64::NAN })
    }
    fn fresh(&mut self, frame: &SensorFrame<'_>) -> Option<[PadReading; 3]> {
        let stamp = frame.stamp(self.slots[0]);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        self.last = stamp;
        Some(self.slots.map(|s| WEISS_6X13.read(frame.read(s), THRESHOLD)))
    }
}

fn grasp_descriptor(id: &str, doc: &str) -> ComponentDescriptor {
    ComponentDescriptor::condition(id)
        .doc(doc)
        .requires("barrett.strain")
        .requires("weiss.f1")
        .requires("weiss.f2")
        .requires("weiss.f3")
        .attribute(
            AttrSpec::number("contact_torque", "N·m")
                .doc("Strain that counts as contact.")
                .range(0.001, 1.0)
                .default_number(0.03),
        )
}

/// `grasp_stable`: fingers in contact that oppose each other (F3 and F1 or
/// F2), their forces and fingertip patterns steady for `window_s` against the
/// window's start (a relative force change beyond `max_force_change`, or a
/// pattern change beyond `max_pattern_change`, restarts the window).
pub struct GraspStable {
    strain: Strain,
    tips: Tips,
    window_s: f64,
    max_force_change: f64,
    max_pattern_change: f64,
    since: Option<(f64, [f64; 3])>,
    images: [PatternReference; 3],
    touch: [bool; 3],
    holds: bool,
}

impl Component for GraspStable {
    const ID: &'static str = "barrett.grasp_stable";
    fn descriptor() -> ComponentDescriptor {
        grasp_descriptor(
            Self::ID,
            "Holds while opposing fingers touch with steady forces and no fingertip slip for `window_s`.",
        )
        .attribute(AttrSpec::number("window_s", "s").range(0.005, 5.0).default_number(0.05))
        .attribute(AttrSpec::number("max_force_change", "").range(0.001, 1.0).default_number(0.15))
        .attribute(AttrSpec::number("max_pattern_change", "").range(0.005, 1.0).default_number(0.03))
    }
}

impl TransitionCondition for GraspStable {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            strain: Strain {
                slot: checked(channels, 0, 3, "barrett.strain")?,
                last: f64::NAN,
                contact_torque: a.number("contact_torque")?,
            },
            tips: Tips::new(channels, 1)?,
            window_s: a.number("window_s")?,
            max_force_change: a.number("max_force_change")?,
            max_pattern_change: a.number("max_pattern_change")?,
            since: None,
            images: [PatternReference::default(); 3],
            touch: [false; 3],
            holds: false,
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.since = None;
        self.touch = [false; 3];
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        if let Some(t) = self.strain.fresh(frame) {
            self.touch = t;
        }
        let stamp = frame.stamp(self.tips.slots[0]);
        let Some(now) = self.tips.fresh(frame) else {
            return Ok(self.holds);
        };
        if !opposing(&self.touch) {
            self.since = None;
            self.holds = false;
            return Ok(false);
        }
        let forces = finger_forces(frame.read(self.strain.slot), STRAIN_LEVER);
        let steady = self.since.is_some_and(|(_, then)| {
            (0..3).filter(|k| self.touch[*k]).all(|k| {
                let change = (then[k] - forces[k]).abs() / forces[k].abs().max(1e-9);
                let pattern = self.images[k].change_read(frame.read(self.tips.slots[k]), &now[k]);
                let allowed = self.max_pattern_change + NOISE_MARGIN * now[k].pattern_noise(TACTILE_NOISE);
                change <= self.max_force_change && pattern <= allowed
            })
        });
        if !steady {
            self.since = Some((stamp, forces));
            for (img, slot) in self.images.iter_mut().zip(self.tips.slots) {
                *img = PatternReference::new(&frame.read(slot)[..CELLS], THRESHOLD);
            }
        }
        self.holds = self.since.is_some_and(|(t, _)| stamp - t >= self.window_s - 1e-9);
        Ok(self.holds)
    }
}

/// `grasp_lost`: against the first grasp of the state (opposing fingers in
/// contact): a finger that touched lost its contact (strain gauge), or its
/// fingertip's centre of pressure drifted beyond `max_drift`, or its pattern
/// changed beyond `max_pattern_change` (the object sliding through the
/// fingers) — for `frames` consecutive fingertip frames. The JR3's load is
/// not used: it drops when the object is set down while the fingers keep
/// their contact, and a light object is not a lost one.
pub struct GraspLost {
    strain: Strain,
    tips: Tips,
    max_drift: f64,
    max_pattern_change: f64,
    frames: u32,
    reference: Option<([bool; 3], [PadReading; 3])>,
    images: [PatternReference; 3],
    touch: [bool; 3],
    debounce: Debounce,
    holds: bool,
}

impl Component for GraspLost {
    const ID: &'static str = "barrett.grasp_lost";
    fn descriptor() -> ComponentDescriptor {
        grasp_descriptor(
            Self::ID,
            "Holds when a finger that held loses contact, or its fingertip image drifts or changes, for `frames` frames.",
        )
        .attribute(AttrSpec::number("max_drift", "m").range(1e-4, 0.05).default_number(1.5e-3))
        .attribute(AttrSpec::number("max_pattern_change", "").range(0.01, 1.0).default_number(0.05))
        .attribute(AttrSpec::number("frames", "").range(1.0, 1000.0).default_number(3.0))
    }
}

impl TransitionCondition for GraspLost {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            strain: Strain {
                slot: checked(channels, 0, 3, "barrett.strain")?,
                last: f64::NAN,
                contact_torque: a.number("contact_torque")?,
            },
            tips: Tips::new(channels, 1)?,
            max_drift: a.number("max_drift")?,
            max_pattern_change: a.number("max_pattern_change")?,
            frames: a.number("frames")? as u32,
            reference: None,
            images: [PatternReference::default(); 3],
            touch: [false; 3],
            debounce: Debounce::default(),
            holds: false,
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.reference = None;
        self.touch = [false; 3];
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        if let Some(t) = self.strain.fresh(frame) {
            self.touch = t;
        }
        let Some(now) = self.tips.fresh(frame) else { return Ok(self.holds) };
        let Some((touched, then)) = self.reference else {
            if opposing(&self.touch) && (0..3).all(|k| !self.touch[k] || now[k].active > 0) {
                self.reference = Some((self.touch, now));
                for (img, slot) in self.images.iter_mut().zip(self.tips.slots) {
                    *img = PatternReference::new(&frame.read(slot)[..CELLS], THRESHOLD);
                }
            }
            return Ok(false);
        };
        let lost = (0..3).filter(|k| touched[*k]).any(|k| {
            !self.touch[k]
                || now[k].cop_distance(&then[k]) > self.max_drift
                || self.images[k].change_read(frame.read(self.tips.slots[k]), &now[k])
                    > self.max_pattern_change + NOISE_MARGIN * now[k].pattern_noise(TACTILE_NOISE)
        });
        self.holds = self.debounce.update(lost, self.frames);
        Ok(self.holds)
    }
}

/// `collision`: an unexpected wrench at the JR3, tared at the state's entry;
/// beyond the tare, a pull of up to `payload_allowance` along the approach
/// (the sensor's −z: a carried object) is expected. Any other force beyond
/// `force`, or torque beyond `torque`, for `samples` consecutive samples.
pub struct Collision {
    slot: ChannelSlot,
    watch: WrenchWatch,
}

impl Component for Collision {
    const ID: &'static str = "jr3.collision";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::condition(Self::ID)
            .doc("Holds when the JR3's wrench, tared at the state's entry, exceeds `force` or `torque` for `samples` samples.")
            .requires("jr3.wrench")
            .attribute(AttrSpec::number("force", "N").range(1.0, 200.0).default_number(25.0))
            .attribute(AttrSpec::number("torque", "N·m").range(0.1, 12.0).default_number(3.0))
            .attribute(AttrSpec::number("samples", "").range(1.0, 1000.0).default_number(5.0))
            .attribute(
                AttrSpec::number("payload_allowance", "N")
                    .doc("Pull along the approach taken as a carried object (3 kg at g + 2 m/s², assumed).")
                    .range(0.0, 200.0)
                    .default_number(3.0 * 11.81),
            )
    }
}

impl TransitionCondition for Collision {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            slot: checked(channels, 0, 6, "jr3.wrench")?,
            watch: WrenchWatch::new(
                a.number("force")?,
                a.number("torque")?,
                a.number("samples")? as u32,
                a.number("payload_allowance")?,
            ),
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.watch.reset();
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        Ok(self.watch.observe(frame.stamp(self.slot), frame.read(self.slot)))
    }
}

#[cfg(test)]
mod tests {
    //! The conditions fed synthetic frames: noise alone, fingers touching
    //! and letting go, a fingertip image sliding, a JR3 push.

    use eima_plugin_api::{AttrValue, ComponentKind};
    use eima_sim_world::Rng;

    use super::*;
    use crate::spec::{STRAIN_NOISE, TACTILE_NOISE, TACTILE_PERIOD};

    const STRAIN: ChannelSlot = ChannelSlot { index: 0, offset: 0, len: 3 };
    const TIPS: [ChannelSlot; 3] = [
        ChannelSlot { index: 1, offset: 3, len: CELLS as u32 },
        ChannelSlot { index: 2, offset: 3 + CELLS as u32, len: CELLS as u32 },
        ChannelSlot { index: 3, offset: 3 + 2 * CELLS as u32, len: CELLS as u32 },
    ];

    fn build<T: TransitionCondition>(given: &[(&str, f64)], channels: &[ChannelSlot]) -> T {
        let d = eima_plugin_api::__private::describe::<T>(ComponentKind::Condition);
        let mut set = AttributeSet::new();
        for (k, v) in given {
            set.set(k, AttrValue::Number(*v));
        }
        T::build(&AttributeSet::resolve(&d.attributes, &set).unwrap(), channels).unwrap()
    }

    /// One frame: the fingers' forces (N at the pad) and each fingertip's
    /// image (a patch along rows 3..10 of the middle columns, rippled from
    /// `shift` m), with the sensors' noise.
    fn frame(forces: [f64; 3], shift: f64, rng: &mut Rng) -> Vec<f64> {
        let mut data = vec![0.0; 3 + 3 * CELLS];
        for k in 0..3 {
            data[k] = STRAIN_ZERO + forces[k] * STRAIN_LEVER * STRAIN_COUNTS_PER_NM + rng.noise() * STRAIN_NOISE;
            for i in 0..CELLS {
                let (row, col) = (i / WEISS_6X13.cols, i % WEISS_6X13.cols);
                let mut c = 0.0;
                if forces[k] > 0.0 && (3..10).contains(&row) && (2..4).contains(&col) {
                    let z = row as f64 * WEISS_6X13.pitch + shift;
                    c = 60.0 * forces[k] * (1.0 + 0.2 * (std::f64::consts::TAU * z / 0.007).sin());
                }
                data[3 + k * CELLS + i] = (c + rng.noise() * TACTILE_NOISE).max(0.0).round();
            }
        }
        data
    }

    /// Feeds `n` frames from `make(k)`; the first frame at which `c` held.
    fn first_hold<T: TransitionCondition>(
        c: &mut T,
        n: usize,
        mut make: impl FnMut(usize) -> Vec<f64>,
    ) -> Option<usize> {
        c.enter(&TickContext::default()).unwrap();
        for k in 0..n {
            let data = make(k);
            let t = k as f64 * TACTILE_PERIOD;
            let stamps = [t; 4];
            for _ in 0..4 {
                if c.check(&SensorFrame::new(&data, &stamps), &TickContext { time_s: t, ..TickContext::default() })
                    .unwrap()
                {
                    return Some(k);
                }
            }
        }
        None
    }

    #[test]
    fn finger_contact_is_the_strain_gauges_above_their_noise() {
        let mut rng = Rng::new(1);
        let mut contact = build::<FingerContact>(&[], &[STRAIN]);
        assert_eq!(first_hold(&mut contact, 2000, |_| frame([0.0; 3], 0.0, &mut rng)), None, "noise is no contact");
        let touched =
            first_hold(&mut contact, 100, |k| frame([if k >= 20 { 1.5 } else { 0.0 }, 0.0, 0.0], 0.0, &mut rng));
        assert_eq!(touched, Some(22));
        let mut lost = build::<FingerContactLost>(&[], &[STRAIN]);
        let gone = first_hold(&mut lost, 100, |k| frame(if k >= 30 { [0.0; 3] } else { [2.0; 3] }, 0.0, &mut rng));
        assert_eq!(gone, Some(32));
    }

    #[test]
    fn a_grasp_is_stable_with_opposing_fingers_and_steady_tips_only() {
        let mut rng = Rng::new(2);
        let channels = [STRAIN, TIPS[0], TIPS[1], TIPS[2]];
        let mut stable = build::<GraspStable>(&[], &channels);
        let at = first_hold(&mut stable, 200, |_| frame([5.0, 5.0, 9.0], 0.0, &mut rng)).expect("steady and opposing");
        let window = (0.05 / TACTILE_PERIOD) as usize;
        assert!((window..window + 3).contains(&at), "after its window: {at}");
        // F1 and F2 alone do not oppose each other (F3 is missing).
        assert_eq!(first_hold(&mut stable, 200, |_| frame([5.0, 5.0, 0.0], 0.0, &mut rng)), None);
        // Sliding through the fingers at 50 mm/s: never stable.
        let slide =
            first_hold(&mut stable, 200, |k| frame([5.0, 5.0, 9.0], k as f64 * TACTILE_PERIOD * 0.05, &mut rng));
        assert_eq!(slide, None);
    }

    #[test]
    fn grasp_lost_is_a_finger_letting_go_or_a_fingertip_slip() {
        let mut rng = Rng::new(3);
        let channels = [STRAIN, TIPS[0], TIPS[1], TIPS[2]];
        let mut lost = build::<GraspLost>(&[], &channels);
        // Held with noise and the force wandering ±10 %: never lost.
        let held = first_hold(&mut lost, 3000, |k| {
            let s = 1.0 + 0.1 * (k as f64 * 0.01).sin();
            frame([5.0 * s, 5.0 * s, 9.0 * s], 0.0, &mut rng)
        });
        assert_eq!(held, None);
        // Sliding from frame 50: lost within 3 mm.
        let slid = first_hold(&mut lost, 400, |k| {
            frame([5.0, 5.0, 9.0], k.saturating_sub(50) as f64 * TACTILE_PERIOD * 0.05, &mut rng)
        })
        .expect("a slip is felt");
        assert!(slid > 50 && (slid - 50) as f64 * TACTILE_PERIOD * 50.0 < 3.0, "at frame {slid}");
        // F3 lets go at frame 40.
        let released =
            first_hold(&mut lost, 100, |k| frame([5.0, 5.0, if k >= 40 { 0.0 } else { 9.0 }], 0.0, &mut rng));
        assert_eq!(released, Some(42));
    }

    #[test]
    fn a_jr3_collision_is_a_sustained_push_not_a_carried_load() {
        let mut rng = Rng::new(4);
        let slot = ChannelSlot { index: 0, offset: 0, len: 6 };
        let mut c = build::<Collision>(&[], &[slot]);
        c.enter(&TickContext::default()).unwrap();
        let mut fired = None;
        for k in 0..4000 {
            // A 2.5 kg object lifted from sample 200 (not in the tare), a
            // 1 ms spike of 40 N at 1000, a sustained 40 N push from 3000.
            let load = if k >= 200 { -2.5 * 9.81 } else { 0.0 };
            let push = if k == 1000 || k >= 3000 { 40.0 } else { 0.0 };
            let q = |v: f64| (v / 0.0122).round() * 0.0122;
            let w = [q(push + rng.noise() * 0.05), q(rng.noise() * 0.05), q(load + rng.noise() * 0.05), 0.0, 0.0, 0.0];
            let stamps = [k as f64 * 0.001];
            if c.check(&SensorFrame::new(&w, &stamps), &TickContext::default()).unwrap() {
                fired = Some(k);
                break;
            }
        }
        assert_eq!(fired, Some(3004));
    }
}
