//! The platform's transition conditions, from its own sensors only: the
//! Barrett's strain gauges and fingertip arrays, and the JR3. Each looks at
//! new samples only and is debounced over consecutive samples.

use eima_plugin_api::{
    Attributes, ChannelId, Component, Input, Inputs, PluginError, SensorFrame, TickContext, TransitionCondition,
};
use eima_sensing::{Debounce, PadReading, PatternReference, WEISS_6X13, WrenchWatch};

use crate::{
    Both,
    hand::{ContactAttributes, finger_forces},
    spec::{
        BARRETT_STRAIN, JR3_WRENCH, STRAIN_COUNTS_PER_NM, STRAIN_LEVER, STRAIN_ZERO, TACTILE_NOISE, TIP_CELLS,
        WEISS_F1, WEISS_F2, WEISS_F3,
    },
};

/// Cells at or below this many counts are unloaded (ten times the arrays' noise).
const THRESHOLD: f64 = 30.0;
/// How many times the arrays' own pattern noise a pattern change must exceed
/// beyond its limit (a light touch's pattern wavers with the noise alone).
const NOISE_MARGIN: f64 = 3.0;

/// The strain gauges, the last stamp seen and the contact threshold.
#[derive(Debug, Clone, Copy)]
struct Strain {
    input: Input<[f64; 3]>,
    last: f64,
    contact_torque: f64,
}

impl Strain {
    fn new(inputs: &Inputs<'_>, contact: &ContactAttributes) -> Result<Self, PluginError> {
        Ok(Self { input: inputs.get(BARRETT_STRAIN)?, last: f64::NAN, contact_torque: contact.contact_torque })
    }

    /// Which fingers feel contact, if a new sample arrived.
    fn fresh(&mut self, frame: &SensorFrame<'_>) -> Option<[bool; 3]> {
        let stamp = frame.stamp_of(&self.input);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        self.last = stamp;
        let touch = |c: f64| (c - STRAIN_ZERO) / STRAIN_COUNTS_PER_NM > self.contact_torque;
        Some(frame.get(&self.input).map_or([false; 3], |s| s.map(touch)))
    }
}

/// How many consecutive samples must agree (`barrett.finger_contact`, `barrett.finger_contact_lost`).
#[derive(Attributes, Clone, Debug)]
pub struct SamplesAttributes {
    /// Consecutive samples that must agree.
    #[attr(range = (1, 100), default = 3)]
    pub samples: u32,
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
            const DOC: &'static str = $doc;
            type Attributes = Both<ContactAttributes, SamplesAttributes>;
        }
        impl TransitionCondition for $t {
            const READS: &'static [ChannelId] = &[BARRETT_STRAIN.id()];
            fn build(Both(contact, a): Self::Attributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
                let strain = Strain::new(inputs, &contact)?;
                Ok(Self { strain, samples: a.samples, debounce: Debounce::default(), holds: false })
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

/// What the grasp conditions read: the strain gauges, then the three fingertip arrays.
const GRASP_READS: &[ChannelId] = &[BARRETT_STRAIN.id(), WEISS_F1.id(), WEISS_F2.id(), WEISS_F3.id()];

/// The three fingertip arrays.
#[derive(Debug, Clone, Copy)]
struct Tips {
    inputs: [Input<[f64; TIP_CELLS]>; 3],
    last: f64,
}

impl Tips {
    fn new(inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { inputs: [inputs.get(WEISS_F1)?, inputs.get(WEISS_F2)?, inputs.get(WEISS_F3)?], last: f64::NAN })
    }
    /// Fingertip `k`'s image (unloaded if it never published).
    fn image<'a>(&self, frame: &SensorFrame<'a>, k: usize) -> &'a [f64; TIP_CELLS] {
        frame.get(&self.inputs[k]).unwrap_or(&[0.0; TIP_CELLS])
    }
    fn stamp(&self, frame: &SensorFrame<'_>) -> f64 {
        frame.stamp_of(&self.inputs[0])
    }
    fn fresh(&mut self, frame: &SensorFrame<'_>) -> Option<[PadReading; 3]> {
        let stamp = self.stamp(frame);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        self.last = stamp;
        Some([0, 1, 2].map(|k| WEISS_6X13.read(self.image(frame, k), THRESHOLD)))
    }
    /// The present images as the references of pattern changes.
    fn references(&self, frame: &SensorFrame<'_>, images: &mut [PatternReference; 3]) {
        for (k, img) in images.iter_mut().enumerate() {
            *img = PatternReference::new(self.image(frame, k), THRESHOLD);
        }
    }
}

/// The attributes of `barrett.grasp_stable` (besides [`ContactAttributes`]).
#[derive(Attributes, Clone, Debug)]
pub struct GraspStableAttributes {
    /// How long the forces and fingertip patterns must stay steady.
    #[attr(unit = "s", range = (0.005, 5.0), default = 0.05)]
    pub window_s: f64,
    /// The largest relative change of a finger's force within the window.
    #[attr(range = (0.001, 1.0), default = 0.15)]
    pub max_force_change: f64,
    /// The largest change of a fingertip's pattern within the window (beyond its noise).
    #[attr(range = (0.005, 1.0), default = 0.03)]
    pub max_pattern_change: f64,
}

/// `grasp_stable`: fingers in contact that oppose each other (F3 and F1 or
/// F2), their forces and fingertip patterns steady for `window_s` against the
/// window's start (a relative force change beyond `max_force_change`, or a
/// pattern change beyond `max_pattern_change`, restarts the window).
pub struct GraspStable {
    a: GraspStableAttributes,
    strain: Strain,
    tips: Tips,
    since: Option<(f64, [f64; 3])>,
    images: [PatternReference; 3],
    touch: [bool; 3],
    holds: bool,
}

impl Component for GraspStable {
    const ID: &'static str = "barrett.grasp_stable";
    const DOC: &'static str =
        "Holds while opposing fingers touch with steady forces and no fingertip slip for `window_s`.";
    type Attributes = Both<ContactAttributes, GraspStableAttributes>;
}

impl TransitionCondition for GraspStable {
    const READS: &'static [ChannelId] = GRASP_READS;

    fn build(Both(contact, a): Self::Attributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            a,
            strain: Strain::new(inputs, &contact)?,
            tips: Tips::new(inputs)?,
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
        let stamp = self.tips.stamp(frame);
        let Some(now) = self.tips.fresh(frame) else {
            return Ok(self.holds);
        };
        if !opposing(&self.touch) {
            self.since = None;
            self.holds = false;
            return Ok(false);
        }
        let forces = frame.get(&self.strain.input).map_or([0.0; 3], |s| finger_forces(s, STRAIN_LEVER));
        let a = &self.a;
        let steady = self.since.is_some_and(|(_, then)| {
            (0..3).filter(|k| self.touch[*k]).all(|k| {
                let change = (then[k] - forces[k]).abs() / forces[k].abs().max(1e-9);
                let pattern = self.images[k].change_read(self.tips.image(frame, k), &now[k]);
                let allowed = a.max_pattern_change + NOISE_MARGIN * now[k].pattern_noise(TACTILE_NOISE);
                change <= a.max_force_change && pattern <= allowed
            })
        });
        if !steady {
            self.since = Some((stamp, forces));
            self.tips.references(frame, &mut self.images);
        }
        self.holds = self.since.is_some_and(|(t, _)| stamp - t >= self.a.window_s - 1e-9);
        Ok(self.holds)
    }
}

/// The attributes of `barrett.grasp_lost` (besides [`ContactAttributes`]).
#[derive(Attributes, Clone, Debug)]
pub struct GraspLostAttributes {
    /// How far a fingertip's centre of pressure may drift from the grasp's.
    #[attr(unit = "m", range = (1e-4, 0.05), default = 1.5e-3)]
    pub max_drift: f64,
    /// The largest change of a fingertip's pattern from the grasp's (beyond its noise).
    #[attr(range = (0.01, 1.0), default = 0.05)]
    pub max_pattern_change: f64,
    /// Consecutive fingertip frames that must agree.
    #[attr(range = (1, 1000), default = 3)]
    pub frames: u32,
}

/// `grasp_lost`: against the first grasp of the state (opposing fingers in
/// contact): a finger that touched lost its contact (strain gauge), or its
/// fingertip's centre of pressure drifted beyond `max_drift`, or its pattern
/// changed beyond `max_pattern_change` (the object sliding through the
/// fingers) — for `frames` consecutive fingertip frames. The JR3's load is
/// not used: it drops when the object is set down while the fingers keep
/// their contact, and a light object is not a lost one.
pub struct GraspLost {
    a: GraspLostAttributes,
    strain: Strain,
    tips: Tips,
    reference: Option<([bool; 3], [PadReading; 3])>,
    images: [PatternReference; 3],
    touch: [bool; 3],
    debounce: Debounce,
    holds: bool,
}

impl Component for GraspLost {
    const ID: &'static str = "barrett.grasp_lost";
    const DOC: &'static str =
        "Holds when a finger that held loses contact, or its fingertip image drifts or changes, for `frames` frames.";
    type Attributes = Both<ContactAttributes, GraspLostAttributes>;
}

impl TransitionCondition for GraspLost {
    const READS: &'static [ChannelId] = GRASP_READS;

    fn build(Both(contact, a): Self::Attributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            a,
            strain: Strain::new(inputs, &contact)?,
            tips: Tips::new(inputs)?,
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
                self.tips.references(frame, &mut self.images);
            }
            return Ok(false);
        };
        let a = &self.a;
        let lost = (0..3).filter(|k| touched[*k]).any(|k| {
            !self.touch[k]
                || now[k].cop_distance(&then[k]) > a.max_drift
                || self.images[k].change_read(self.tips.image(frame, k), &now[k])
                    > a.max_pattern_change + NOISE_MARGIN * now[k].pattern_noise(TACTILE_NOISE)
        });
        self.holds = self.debounce.update(lost, a.frames);
        Ok(self.holds)
    }
}

/// The attributes of `jr3.collision`.
#[derive(Attributes, Clone, Debug)]
pub struct CollisionAttributes {
    /// Force beyond the tare (and the carried load) that is a collision.
    #[attr(unit = "N", range = (1, 200), default = 25.0)]
    pub force: f64,
    /// Torque beyond the tare that is a collision.
    #[attr(unit = "N·m", range = (0.1, 12.0), default = 3.0)]
    pub torque: f64,
    /// Consecutive samples that must agree.
    #[attr(range = (1, 1000), default = 5)]
    pub samples: u32,
    /// Pull along the approach taken as a carried object (3 kg at g + 2 m/s², assumed).
    #[attr(unit = "N", range = (0, 200), default = 3.0 * 11.81)]
    pub payload_allowance: f64,
}

/// `collision`: an unexpected wrench at the JR3, tared at the state's entry;
/// beyond the tare, a pull of up to `payload_allowance` along the approach
/// (the sensor's −z: a carried object) is expected. Any other force beyond
/// `force`, or torque beyond `torque`, for `samples` consecutive samples.
pub struct Collision {
    wrench: Input<[f64; 6]>,
    watch: WrenchWatch,
}

impl Component for Collision {
    const ID: &'static str = "jr3.collision";
    const DOC: &'static str =
        "Holds when the JR3's wrench, tared at the state's entry, exceeds `force` or `torque` for `samples` samples.";
    type Attributes = CollisionAttributes;
}

impl TransitionCondition for Collision {
    const READS: &'static [ChannelId] = &[JR3_WRENCH.id()];

    fn build(a: CollisionAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        let watch = WrenchWatch::new(a.force, a.torque, a.samples, a.payload_allowance);
        Ok(Self { wrench: inputs.get(JR3_WRENCH)?, watch })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.watch.reset();
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        let stamp = frame.stamp_of(&self.wrench);
        Ok(frame.get(&self.wrench).map_or(self.watch.holds(), |w| self.watch.observe(stamp, w)))
    }
}

#[cfg(test)]
mod tests {
    //! The conditions fed synthetic frames: noise alone, fingers touching
    //! and letting go, a fingertip image sliding, a JR3 push.

    use eima_plugin_api::ChannelSlot;
    use eima_sim_world::Rng;

    use super::*;
    use crate::spec::{STRAIN_NOISE, TACTILE_NOISE, TACTILE_PERIOD};

    const CELLS: usize = TIP_CELLS;
    const STRAIN: ChannelSlot = ChannelSlot { index: 0, offset: 0, len: 3 };
    const TIPS: [ChannelSlot; 3] = [
        ChannelSlot { index: 1, offset: 3, len: CELLS as u32 },
        ChannelSlot { index: 2, offset: 3 + CELLS as u32, len: CELLS as u32 },
        ChannelSlot { index: 3, offset: 3 + 2 * CELLS as u32, len: CELLS as u32 },
    ];

    /// The condition at its defaults, reading `channels` (one slot per READS).
    fn build<T: TransitionCondition>(channels: &[ChannelSlot]) -> T {
        T::build(T::Attributes::defaults().unwrap(), &Inputs::new(T::ID, T::READS, channels)).unwrap()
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
        let mut contact = build::<FingerContact>(&[STRAIN]);
        assert_eq!(first_hold(&mut contact, 2000, |_| frame([0.0; 3], 0.0, &mut rng)), None, "noise is no contact");
        let touched =
            first_hold(&mut contact, 100, |k| frame([if k >= 20 { 1.5 } else { 0.0 }, 0.0, 0.0], 0.0, &mut rng));
        assert_eq!(touched, Some(22));
        let mut lost = build::<FingerContactLost>(&[STRAIN]);
        let gone = first_hold(&mut lost, 100, |k| frame(if k >= 30 { [0.0; 3] } else { [2.0; 3] }, 0.0, &mut rng));
        assert_eq!(gone, Some(32));
    }

    #[test]
    fn a_grasp_is_stable_with_opposing_fingers_and_steady_tips_only() {
        let mut rng = Rng::new(2);
        let channels = [STRAIN, TIPS[0], TIPS[1], TIPS[2]];
        let mut stable = build::<GraspStable>(&channels);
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
        let mut lost = build::<GraspLost>(&channels);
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
        let mut c = build::<Collision>(&[slot]);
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
