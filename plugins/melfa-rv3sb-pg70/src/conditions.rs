//! The platform's transition conditions, computed from the sensor frame
//! only: the Weiss pads' images and the arm's wrench estimate. Each looks at
//! new samples only (a sample's stamp tells) and is debounced over
//! consecutive samples against the sensors' noise.

use eima_plugin_api::{
    AttrSpec, AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError, SensorFrame, TickContext,
    TransitionCondition,
};

use eima_sensing::{Debounce, PadReading, PatternReference, WrenchWatch};

use crate::spec::{WEISS_CELLS, WEISS_PAD};

/// The two pads' channel slots and the last frame stamp seen.
#[derive(Debug, Clone, Copy)]
struct Pads {
    slots: [ChannelSlot; 2],
    last: f64,
}

impl Pads {
    fn new(channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self { slots: pad_slots(channels)?, last: f64::NAN })
    }

    /// Both pads' readings if a new frame arrived since the last call.
    fn fresh(&mut self, frame: &SensorFrame<'_>, threshold: f64) -> Option<[PadReading; 2]> {
        let stamp = frame.stamp(self.slots[0]);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        self.last = stamp;
        Some(self.slots.map(|s| WEISS_PAD.read(frame.read(s), threshold)))
    }
}

/// The two pad channels, checked to be Weiss images (84 cells each), so
/// nothing on the hot path can index past them.
pub(crate) fn pad_slots(channels: &[ChannelSlot]) -> Result<[ChannelSlot; 2], PluginError> {
    match channels {
        [l, r, ..] if l.len as usize == WEISS_CELLS && r.len as usize == WEISS_CELLS => Ok([*l, *r]),
        _ => Err(PluginError::new(format!(
            "the pad channels must hold {WEISS_CELLS} cells each (6 × 14 Weiss images); got {:?}",
            channels.iter().map(|c| c.len).collect::<Vec<_>>()
        ))),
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

/// Whether any pad touches something, debounced: `LOST = false` is
/// `finger_contact` (either pad touches), `LOST = true` is
/// `finger_contact_lost` (neither does).
pub struct PadContact<const LOST: bool> {
    pads: Pads,
    s: PadSettings,
    debounce: Debounce,
    holds: bool,
}

/// `finger_contact`: either pad touches something.
pub type FingerContact = PadContact<false>;
/// `finger_contact_lost`: neither pad touches anything.
pub type FingerContactLost = PadContact<true>;

impl Component for PadContact<false> {
    const ID: &'static str = "weiss.finger_contact";
    fn descriptor() -> ComponentDescriptor {
        pad_descriptor(Self::ID, "Holds once either pad has been touching something for `frames` frames.")
    }
}

impl Component for PadContact<true> {
    const ID: &'static str = "weiss.finger_contact_lost";
    fn descriptor() -> ComponentDescriptor {
        pad_descriptor(Self::ID, "Holds once neither pad has touched anything for `frames` frames.")
    }
}

impl<const LOST: bool> TransitionCondition for PadContact<LOST>
where
    PadContact<LOST>: Component,
{
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self { pads: Pads::new(channels)?, s: PadSettings::new(a)?, debounce: Debounce::default(), holds: false })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        if let Some([l, r]) = self.pads.fresh(frame, self.s.threshold) {
            let touching = self.s.touches(&l) || self.s.touches(&r);
            self.holds = self.debounce.update(touching != LOST, self.s.frames);
        }
        Ok(self.holds)
    }
}

/// `grasp_stable`: both pads in contact with at least `min_force` and
/// `min_cells`, and for the last `window_s` steady against the images at the
/// window's start: neither pad's centre of pressure moved more than
/// `max_cop_motion`, its force by more than `max_force_change` (relative) or
/// its pattern by more than `max_pattern_change`. Anything beyond restarts
/// the window.
pub struct GraspStable {
    pads: Pads,
    s: PadSettings,
    window_s: f64,
    max_cop_motion: f64,
    max_force_change: f64,
    max_pattern_change: f64,
    /// When the window started, and the pads then.
    since: Option<(f64, [PadReading; 2])>,
    images: [PatternReference; 2],
    holds: bool,
}

impl Component for GraspStable {
    const ID: &'static str = "weiss.grasp_stable";
    fn descriptor() -> ComponentDescriptor {
        pad_descriptor(
            Self::ID,
            "Holds while both pads touch and their centres of pressure, forces and patterns have been steady for `window_s`.",
        )
        .attribute(
            AttrSpec::number("window_s", "s")
                .doc("How long the grasp must have been steady.")
                .range(0.005, 5.0)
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
        .attribute(
            AttrSpec::number("max_pattern_change", "")
                .doc("Largest change of a pad's normalised image in the window (see grasp_lost).")
                .range(0.005, 1.0)
                .default_number(0.03),
        )
    }
}

impl TransitionCondition for GraspStable {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            pads: Pads::new(channels)?,
            s: PadSettings::new(a)?,
            window_s: a.number("window_s")?,
            max_cop_motion: a.number("max_cop_motion")?,
            max_force_change: a.number("max_force_change")?,
            max_pattern_change: a.number("max_pattern_change")?,
            since: None,
            images: [PatternReference::default(); 2],
            holds: false,
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.since = None;
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        let stamp = frame.stamp(self.pads.slots[0]);
        let Some(now) = self.pads.fresh(frame, self.s.threshold) else {
            return Ok(self.holds);
        };
        if !now.iter().all(|r| self.s.touches(r)) {
            self.since = None;
            self.holds = false;
            return Ok(false);
        }
        let steady = self.since.is_some_and(|(_, then)| {
            then.iter().zip(&now).zip(&self.images).zip(self.pads.slots).all(|(((p, n), image), slot)| {
                let motion = ((p.cop[0] - n.cop[0]).powi(2) + (p.cop[1] - n.cop[1]).powi(2)).sqrt();
                let change = (p.force - n.force).abs() / n.force.max(1e-9);
                let pattern = image.change_read(frame.read(slot), n);
                motion <= self.max_cop_motion && change <= self.max_force_change && pattern <= self.max_pattern_change
            })
        });
        if !steady {
            // (Re)start the window here.
            self.since = Some((stamp, now));
            for (img, slot) in self.images.iter_mut().zip(self.pads.slots) {
                *img = PatternReference::new(&frame.read(slot)[..WEISS_CELLS], self.s.threshold);
            }
        }
        self.holds = self.since.is_some_and(|(t, _)| stamp - t >= self.window_s - 1e-9);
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
    images: [PatternReference; 2],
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
            pads: Pads::new(channels)?,
            s: PadSettings::new(a)?,
            max_drift: a.number("max_drift")?,
            max_pattern_change: a.number("max_pattern_change")?,
            reference: None,
            images: [PatternReference::default(); 2],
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
                    *img = PatternReference::new(&frame.read(slot)[..WEISS_CELLS], self.s.threshold);
                }
            }
            return Ok(false);
        };
        let mut lost = !touching;
        for (i, (r, n)) in reference.iter().zip(&now).enumerate() {
            let drift = ((r.cop[0] - n.cop[0]).powi(2) + (r.cop[1] - n.cop[1]).powi(2)).sqrt();
            let change = self.images[i].change_read(frame.read(self.pads.slots[i]), n);
            lost |= drift > self.max_drift || change > self.max_pattern_change;
        }
        self.holds = self.debounce.update(lost, self.s.frames);
        Ok(self.holds)
    }
}

/// `collision`: an unexpected external wrench. The arm's current-residual
/// estimate is tared when the state is entered; beyond the tare, a downward
/// pull of up to `payload_allowance` is a load being carried (an object
/// lifted during the state), not a collision. Any other force beyond
/// `force`, or a torque beyond `torque`, for `samples` consecutive samples
/// is a collision.
pub struct Collision {
    slot: ChannelSlot,
    watch: WrenchWatch,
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
            .attribute(
                AttrSpec::number("payload_allowance", "N")
                    .doc("Downward load taken as a carried object: the RV-3SB's 3 kg payload (assumed) at g plus 2 m/s².")
                    .range(0.0, 500.0)
                    .default_number(3.0 * 11.81),
            )
    }
}

impl TransitionCondition for Collision {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        let slot = match channels {
            [s, ..] if s.len == 6 => *s,
            _ => return Err(PluginError::new("melfa.collision reads arm.wrench, which must have 6 values")),
        };
        Ok(Self {
            slot,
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
    //! The conditions fed synthetic frames: noise alone, steady patches,
    //! moving ones, lost ones.

    use eima_plugin_api::{AttrValue, ComponentKind};
    use eima_sim_world::Rng;

    use super::*;
    use crate::spec::{WEISS_COLS, WEISS_FRAME_PERIOD, WEISS_NOISE_COUNTS, WEISS_ROWS};

    const LEFT: ChannelSlot = ChannelSlot { index: 0, offset: 0, len: WEISS_CELLS as u32 };
    const RIGHT: ChannelSlot = ChannelSlot { index: 1, offset: WEISS_CELLS as u32, len: WEISS_CELLS as u32 };

    fn build<T: TransitionCondition>(given: &[(&str, f64)], channels: &[ChannelSlot]) -> T {
        let d = eima_plugin_api::__private::describe::<T>(ComponentKind::Condition);
        let mut set = AttributeSet::new();
        for (k, v) in given {
            set.set(k, AttrValue::Number(*v));
        }
        T::build(&AttributeSet::resolve(&d.attributes, &set).unwrap(), channels).unwrap()
    }

    /// A pad image: rows `rows` of the middle three columns pressed at
    /// `counts`, rippled along the rows from `shift` (m, the object's surface
    /// moving over the pad), plus the pads' noise.
    fn image(rows: std::ops::Range<usize>, counts: f64, shift: f64, rng: &mut Rng) -> [f64; WEISS_CELLS] {
        let mut cells = [0.0; WEISS_CELLS];
        for (i, c) in cells.iter_mut().enumerate() {
            let (row, col) = (i / WEISS_COLS, i % WEISS_COLS);
            if rows.contains(&row) && (2..5).contains(&col) {
                let z = row as f64 * crate::spec::WEISS_PITCH + shift;
                *c = counts * (1.0 + 0.2 * (std::f64::consts::TAU * z / 0.007).sin());
            }
            *c = (*c + rng.noise() * WEISS_NOISE_COUNTS).max(0.0).round();
        }
        cells
    }

    /// Feeds `frames` frames made by `make(k)` for both pads; returns the
    /// first frame at which the condition held.
    fn first_hold<T: TransitionCondition>(
        c: &mut T,
        frames: usize,
        mut make: impl FnMut(usize) -> ([f64; WEISS_CELLS], [f64; WEISS_CELLS]),
    ) -> Option<usize> {
        c.enter(&TickContext::default()).unwrap();
        let mut data = vec![0.0; 2 * WEISS_CELLS];
        for k in 0..frames {
            let (l, r) = make(k);
            data[..WEISS_CELLS].copy_from_slice(&l);
            data[WEISS_CELLS..].copy_from_slice(&r);
            let t = k as f64 * WEISS_FRAME_PERIOD;
            let stamps = [t, t];
            let frame = SensorFrame::new(&data, &stamps);
            // Several control ticks per frame: a condition looks at new frames only.
            for _ in 0..4 {
                if c.check(&frame, &TickContext { time_s: t, ..TickContext::default() }).unwrap() {
                    return Some(k);
                }
            }
        }
        None
    }

    #[test]
    fn noise_alone_is_no_contact_and_a_touch_is_after_three_frames() {
        let mut rng = Rng::new(5);
        let mut contact = build::<FingerContact>(&[], &[LEFT, RIGHT]);
        assert_eq!(
            first_hold(&mut contact, 2000, |_| (image(0..0, 0.0, 0.0, &mut rng), image(0..0, 0.0, 0.0, &mut rng))),
            None
        );
        let touched = first_hold(&mut contact, 100, |k| {
            let rows = if k >= 10 { 5..9 } else { 0..0 };
            (image(rows, 300.0, 0.0, &mut rng), image(0..0, 0.0, 0.0, &mut rng))
        });
        assert_eq!(touched, Some(12), "three frames of contact, the first at frame 10");
        let mut lost = build::<FingerContactLost>(&[], &[LEFT, RIGHT]);
        let gone = first_hold(&mut lost, 100, |k| {
            let rows = if k >= 20 { 0..0 } else { 5..9 };
            (image(rows.clone(), 300.0, 0.0, &mut rng), image(rows, 300.0, 0.0, &mut rng))
        });
        assert_eq!(gone, Some(22));
    }

    #[test]
    fn a_steady_grasp_is_stable_and_a_sliding_one_is_not() {
        let mut rng = Rng::new(6);
        let mut stable = build::<GraspStable>(&[], &[LEFT, RIGHT]);
        let at =
            first_hold(&mut stable, 200, |_| (image(2..12, 280.0, 0.0, &mut rng), image(2..12, 280.0, 0.0, &mut rng)))
                .expect("a steady grasp becomes stable");
        let window = (0.05 / WEISS_FRAME_PERIOD) as usize;
        assert!((window..window + 3).contains(&at), "after its window of {window} frames: {at}");
        // Sliding at 50 mm/s: the ripple moves under the cells and the centre of pressure wanders.
        let sliding = first_hold(&mut stable, 200, |k| {
            let s = k as f64 * WEISS_FRAME_PERIOD * 0.05;
            (image(2..12, 280.0, s, &mut rng), image(2..12, 280.0, s, &mut rng))
        });
        assert_eq!(sliding, None);
        // One pad only: no grasp.
        let one =
            first_hold(&mut stable, 200, |_| (image(2..12, 280.0, 0.0, &mut rng), image(0..0, 0.0, 0.0, &mut rng)));
        assert_eq!(one, None);
    }

    #[test]
    fn grasp_lost_sees_slip_and_release_but_not_noise_or_a_firmer_grip() {
        let mut rng = Rng::new(7);
        let mut lost = build::<GraspLost>(&[], &[LEFT, RIGHT]);
        // Held with noise, the force wandering ±10 %: never lost.
        let held = first_hold(&mut lost, 3000, |k| {
            let f = 280.0 * (1.0 + 0.1 * (k as f64 * 0.01).sin());
            (image(2..12, f, 0.0, &mut rng), image(2..12, f, 0.0, &mut rng))
        });
        assert_eq!(held, None);
        // Sliding at 50 mm/s from frame 50: lost within 3 mm of slip.
        let slid = first_hold(&mut lost, 400, |k| {
            let s = k.saturating_sub(50) as f64 * WEISS_FRAME_PERIOD * 0.05;
            (image(2..12, 280.0, s, &mut rng), image(2..12, 280.0, s, &mut rng))
        })
        .expect("a slip is felt");
        let slip_mm = (slid - 50) as f64 * WEISS_FRAME_PERIOD * 50.0;
        assert!(slid > 50 && slip_mm < 3.0, "felt after {slip_mm} mm");
        // The pads let go at frame 30.
        let released = first_hold(&mut lost, 100, |k| {
            let rows = if k >= 30 { 0..0 } else { 2..12 };
            (image(rows.clone(), 280.0, 0.0, &mut rng), image(rows, 280.0, 0.0, &mut rng))
        });
        assert_eq!(released, Some(32));
        let _ = WEISS_ROWS;
    }

    #[test]
    fn a_collision_is_a_sustained_wrench_beyond_the_tare() {
        let mut rng = Rng::new(8);
        let slot = ChannelSlot { index: 0, offset: 0, len: 6 };
        let mut c = build::<Collision>(&[], &[slot]);
        c.enter(&TickContext::default()).unwrap();
        let mut fired = None;
        for k in 0..3000 {
            // A 2.5 kg object (within the arm's payload) lifted from sample
            // 100 on, so its weight is not in the tare; the estimate's noise
            // and 5 N quantisation; a 40 N push from sample 2000, and a
            // single 40 N spike at sample 1000.
            let push = if k >= 2000 || k == 1000 { 40.0 } else { 0.0 };
            let load = if k >= 100 { -2.5 * 9.81 } else { 0.0 };
            let q = |v: f64| (v / 5.0).round() * 5.0;
            let w = [q(rng.noise() * 2.0 + push), q(rng.noise() * 2.0), q(load + rng.noise() * 2.0), 0.0, 0.0, 0.0];
            let stamps = [k as f64 * 0.0071];
            if c.check(&SensorFrame::new(&w, &stamps), &TickContext::default()).unwrap() {
                fired = Some(k);
                break;
            }
        }
        assert_eq!(fired, Some(2002));
    }
}
