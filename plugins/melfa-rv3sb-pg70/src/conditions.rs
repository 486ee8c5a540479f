//! The platform's transition conditions, computed from the sensor frame
//! only: the Weiss pads' images and the arm's wrench estimate. Each looks at
//! new samples only (a sample's stamp tells) and is debounced over
//! consecutive samples against the sensors' noise.

use eima_plugin_api::{
    AttrSpec, AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError, SensorFrame, TickContext,
    TransitionCondition,
};

use crate::{
    spec::WEISS_CELLS,
    tactile::{PadReading, pattern_change},
};

/// The two pads' channel slots and the last frame stamp seen.
#[derive(Debug, Clone, Copy)]
struct Pads {
    slots: [ChannelSlot; 2],
    last: f64,
}

impl Pads {
    fn new(channels: &[ChannelSlot]) -> Self {
        Self { slots: [channels[0], channels[1]], last: f64::NAN }
    }

    /// Both pads' readings if a new frame arrived since the last call.
    fn fresh(&mut self, frame: &SensorFrame<'_>, threshold: f64) -> Option<[PadReading; 2]> {
        let stamp = frame.stamp(self.slots[0]);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        self.last = stamp;
        Some(self.slots.map(|s| PadReading::new(frame.read(s), threshold)))
    }
}

fn pad_descriptor(id: &str, doc: &str) -> ComponentDescriptor {
    ComponentDescriptor::condition(id)
        .doc(doc)
        .requires("weiss.left")
        .requires("weiss.right")
        .attribute(
            AttrSpec::number("threshold", "counts")
                .doc("A cell above this reading is loaded (the pads' noise is about 3 counts).")
                .range(0.0, 4095.0)
                .default_number(30.0),
        )
        .attribute(
            AttrSpec::number("min_force", "N")
                .doc("Pad force that counts as contact.")
                .range(0.0, 100.0)
                .default_number(0.3),
        )
        .attribute(
            AttrSpec::number("min_cells", "")
                .doc("Loaded cells that count as contact.")
                .range(1.0, 84.0)
                .default_number(2.0),
        )
        .attribute(
            AttrSpec::number("frames", "")
                .doc("Consecutive frames that must agree.")
                .range(1.0, 1000.0)
                .default_number(3.0),
        )
}

struct PadSettings {
    threshold: f64,
    min_force: f64,
    min_cells: usize,
    frames: u32,
}

impl PadSettings {
    fn new(a: &AttributeSet) -> Result<Self, PluginError> {
        Ok(Self {
            threshold: a.number("threshold")?,
            min_force: a.number("min_force")?,
            min_cells: a.number("min_cells")? as usize,
            frames: a.number("frames")? as u32,
        })
    }
    fn touches(&self, r: &PadReading) -> bool {
        r.touches(self.min_force, self.min_cells)
    }
}

/// A count of consecutive agreeing samples.
#[derive(Debug, Clone, Copy, Default)]
struct Debounce {
    run: u32,
}

impl Debounce {
    fn update(&mut self, now: bool, needed: u32) -> bool {
        self.run = if now { self.run.saturating_add(1) } else { 0 };
        self.run >= needed
    }
}

/// `finger_contact`: either pad touches something.
pub struct FingerContact {
    pads: Pads,
    s: PadSettings,
    debounce: Debounce,
    holds: bool,
}

impl Component for FingerContact {
    const ID: &'static str = "weiss.finger_contact";
    fn descriptor() -> ComponentDescriptor {
        pad_descriptor(Self::ID, "Holds once either pad has been touching something for `frames` frames.")
    }
}

impl TransitionCondition for FingerContact {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self { pads: Pads::new(channels), s: PadSettings::new(a)?, debounce: Debounce::default(), holds: false })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        if let Some([l, r]) = self.pads.fresh(frame, self.s.threshold) {
            self.holds = self.debounce.update(self.s.touches(&l) || self.s.touches(&r), self.s.frames);
        }
        Ok(self.holds)
    }
}

/// `finger_contact_lost`: neither pad touches anything.
pub struct FingerContactLost {
    pads: Pads,
    s: PadSettings,
    debounce: Debounce,
    holds: bool,
}

impl Component for FingerContactLost {
    const ID: &'static str = "weiss.finger_contact_lost";
    fn descriptor() -> ComponentDescriptor {
        pad_descriptor(Self::ID, "Holds once neither pad has touched anything for `frames` frames.")
    }
}

impl TransitionCondition for FingerContactLost {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self { pads: Pads::new(channels), s: PadSettings::new(a)?, debounce: Debounce::default(), holds: false })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        if let Some([l, r]) = self.pads.fresh(frame, self.s.threshold) {
            self.holds = self.debounce.update(!self.s.touches(&l) && !self.s.touches(&r), self.s.frames);
        }
        Ok(self.holds)
    }
}

/// Frames kept for the steadiness window of [`GraspStable`] (≥ 0.25 s at 230 Hz).
const WINDOW: usize = 64;

/// `grasp_stable`: both pads in contact with at least `min_force` and
/// `min_cells`, and over the last `window_s` neither pad's centre of
/// pressure moved more than `max_cop_motion` nor its force by more than
/// `max_force_change` (relative).
pub struct GraspStable {
    pads: Pads,
    s: PadSettings,
    window_s: f64,
    max_cop_motion: f64,
    max_force_change: f64,
    history: [(f64, [PadReading; 2]); WINDOW],
    len: usize,
    head: usize,
    holds: bool,
}

impl Component for GraspStable {
    const ID: &'static str = "weiss.grasp_stable";
    fn descriptor() -> ComponentDescriptor {
        pad_descriptor(
            Self::ID,
            "Holds while both pads touch and their centres of pressure and forces have been steady over `window_s`.",
        )
        .attribute(
            AttrSpec::number("window_s", "s")
                .doc("How long the grasp must have been steady.")
                .range(0.005, 0.25)
                .default_number(0.05),
        )
        .attribute(
            AttrSpec::number("max_cop_motion", "m")
                .doc("Largest centre-of-pressure motion in the window.")
                .range(1e-5, 0.02)
                .default_number(5e-4),
        )
        .attribute(
            AttrSpec::number("max_force_change", "")
                .doc("Largest relative force change in the window.")
                .range(0.001, 1.0)
                .default_number(0.15),
        )
    }
}

impl TransitionCondition for GraspStable {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        let mut s = PadSettings::new(a)?;
        s.min_force = s.min_force.max(0.0);
        Ok(Self {
            pads: Pads::new(channels),
            s,
            window_s: a.number("window_s")?,
            max_cop_motion: a.number("max_cop_motion")?,
            max_force_change: a.number("max_force_change")?,
            history: [(0.0, [PadReading::default(); 2]); WINDOW],
            len: 0,
            head: 0,
            holds: false,
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.len = 0;
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        let stamp = frame.stamp(self.pads.slots[0]);
        let Some(now) = self.pads.fresh(frame, self.s.threshold) else {
            return Ok(self.holds);
        };
        if !now.iter().all(|r| self.s.touches(r)) {
            self.len = 0;
            self.holds = false;
            return Ok(false);
        }
        self.history[self.head] = (stamp, now);
        self.head = (self.head + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
        // Steady over the window: compare every kept frame within it with now.
        let mut covered = 0.0_f64;
        let mut steady = true;
        for k in 1..self.len {
            let (t, past) = self.history[(self.head + WINDOW - 1 - k) % WINDOW];
            if stamp - t > self.window_s + 1e-9 {
                break;
            }
            covered = stamp - t;
            for (p, n) in past.iter().zip(&now) {
                let motion = ((p.cop[0] - n.cop[0]).powi(2) + (p.cop[1] - n.cop[1]).powi(2)).sqrt();
                let change = (p.force - n.force).abs() / n.force.max(1e-9);
                steady &= motion <= self.max_cop_motion && change <= self.max_force_change;
            }
        }
        self.holds = steady && covered >= self.window_s - 0.5 * crate::spec::WEISS_FRAME_PERIOD;
        Ok(self.holds)
    }
}

/// `grasp_lost`: the slip signal. Against the pads' images when the state
/// was entered (or when both pads first touched after it): either pad's
/// centre of pressure drifted more than `max_drift`, or either pad's pattern
/// changed by more than `max_pattern_change` (the object's surface sliding
/// over the cells), or either pad lost contact — for `frames` consecutive frames.
pub struct GraspLost {
    pads: Pads,
    s: PadSettings,
    max_drift: f64,
    max_pattern_change: f64,
    reference: Option<[PadReading; 2]>,
    images: [[f64; WEISS_CELLS]; 2],
    debounce: Debounce,
    holds: bool,
}

impl Component for GraspLost {
    const ID: &'static str = "weiss.grasp_lost";
    fn descriptor() -> ComponentDescriptor {
        pad_descriptor(Self::ID, "Holds when, for `frames` frames, a pad's centre of pressure drifts or its pattern changes against the state's first grasp image, or a pad loses contact.")
            .attribute(AttrSpec::number("max_drift", "m").doc("Largest centre-of-pressure drift of a held object.").range(1e-4, 0.05).default_number(1.5e-3))
            .attribute(
                AttrSpec::number("max_pattern_change", "")
                    .doc("Largest change of a pad's normalised image (0 same, 1 disjoint); a held bottle stays below 0.015, one sliding 3 mm exceeds 0.06.")
                    .range(0.01, 1.0)
                    .default_number(0.05),
            )
    }
}

impl TransitionCondition for GraspLost {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            pads: Pads::new(channels),
            s: PadSettings::new(a)?,
            max_drift: a.number("max_drift")?,
            max_pattern_change: a.number("max_pattern_change")?,
            reference: None,
            images: [[0.0; WEISS_CELLS]; 2],
            debounce: Debounce::default(),
            holds: false,
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.reference = None;
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        let Some(now) = self.pads.fresh(frame, self.s.threshold) else {
            return Ok(self.holds);
        };
        let touching = now.iter().all(|r| self.s.touches(r));
        let Some(reference) = self.reference else {
            if touching {
                self.reference = Some(now);
                for (img, slot) in self.images.iter_mut().zip(self.pads.slots) {
                    img.copy_from_slice(&frame.read(slot)[..WEISS_CELLS]);
                }
            }
            return Ok(false);
        };
        let mut lost = !touching;
        for (i, (r, n)) in reference.iter().zip(&now).enumerate() {
            let drift = ((r.cop[0] - n.cop[0]).powi(2) + (r.cop[1] - n.cop[1]).powi(2)).sqrt();
            let change = pattern_change(frame.read(self.pads.slots[i]), &self.images[i], self.s.threshold);
            lost |= drift > self.max_drift || change > self.max_pattern_change;
        }
        self.holds = self.debounce.update(lost, self.s.frames);
        Ok(self.holds)
    }
}

/// `collision`: an unexpected external wrench. The arm's current-residual
/// estimate is tared when the state is entered (so a held object's weight
/// is expected), then a force beyond `force` or a torque beyond `torque`
/// for `samples` consecutive samples is a collision.
pub struct Collision {
    slot: ChannelSlot,
    force: f64,
    torque: f64,
    samples: u32,
    tare: Option<[f64; 6]>,
    last: f64,
    debounce: Debounce,
    holds: bool,
}

impl Component for Collision {
    const ID: &'static str = "melfa.collision";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::condition(Self::ID)
            .doc("Holds when the wrench estimate, tared at the state's entry, exceeds `force` or `torque` for `samples` samples.")
            .requires("arm.wrench")
            .attribute(AttrSpec::number("force", "N").doc("Force beyond the tare that is a collision.").range(1.0, 500.0).default_number(25.0))
            .attribute(AttrSpec::number("torque", "N·m").doc("Torque beyond the tare that is a collision.").range(0.1, 100.0).default_number(5.0))
            .attribute(AttrSpec::number("samples", "").doc("Consecutive samples that must agree.").range(1.0, 100.0).default_number(3.0))
    }
}

impl TransitionCondition for Collision {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            slot: channels[0],
            force: a.number("force")?,
            torque: a.number("torque")?,
            samples: a.number("samples")? as u32,
            tare: None,
            last: f64::NAN,
            debounce: Debounce::default(),
            holds: false,
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.tare = None;
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        let stamp = frame.stamp(self.slot);
        if !stamp.is_finite() || stamp == self.last {
            return Ok(self.holds);
        }
        self.last = stamp;
        let Ok(w): Result<[f64; 6], _> = frame.read(self.slot).try_into() else {
            return Err(PluginError::new("arm.wrench must have 6 values"));
        };
        let Some(tare) = self.tare else {
            self.tare = Some(w);
            return Ok(false);
        };
        let norm = |a: usize| {
            ((w[a] - tare[a]).powi(2) + (w[a + 1] - tare[a + 1]).powi(2) + (w[a + 2] - tare[a + 2]).powi(2)).sqrt()
        };
        let hit = norm(0) > self.force || norm(3) > self.torque;
        self.holds = self.debounce.update(hit, self.samples);
        Ok(self.holds)
    }
}
