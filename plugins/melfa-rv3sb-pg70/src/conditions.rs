//! The platform's transition conditions, computed from the sensor frame
//! only: the Weiss pads' images and the arm's wrench estimate. Each looks at
//! new samples only (a sample's stamp tells) and is debounced over
//! consecutive samples against the sensors' noise.

use eima_plugin_api::{
    Attributes, ChannelId, Component, Input, Inputs, PluginError, SensorFrame, TickContext, TransitionCondition,
    channels::ARM_WRENCH,
};

use eima_sensing::{Debounce, PadReading, PatternReference, WrenchWatch};

use crate::{
    Flattened,
    spec::{WEISS_CELLS, WEISS_LEFT, WEISS_PAD, WEISS_RIGHT},
};

/// A pad's image: [`WEISS_CELLS`] counts.
type Image = [f64; WEISS_CELLS];

/// What the pad conditions read.
const PAD_READS: &[ChannelId] = &[WEISS_LEFT.id(), WEISS_RIGHT.id()];

/// The two pads' inputs and the stamp of the last frame read.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pads {
    inputs: [Input<Image>; 2],
    /// The left pad's stamp when [`fresh`](Self::fresh) last read them
    /// (NaN: never).
    pub(crate) last: f64,
}

impl Pads {
    /// The pads' inputs of a component that reads `weiss.left` and `weiss.right`.
    pub(crate) fn new(inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { inputs: [inputs.get(WEISS_LEFT)?, inputs.get(WEISS_RIGHT)?], last: f64::NAN })
    }

    /// Both pads' readings and images if a new frame arrived since the last call.
    pub(crate) fn fresh<'a>(
        &mut self,
        frame: &SensorFrame<'a>,
        threshold: f64,
    ) -> Option<([PadReading; 2], [&'a Image; 2])> {
        let stamp = frame.stamp_of(&self.inputs[0]);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        let images = [frame.get(&self.inputs[0])?, frame.get(&self.inputs[1])?];
        self.last = stamp;
        Some((images.map(|cells| WEISS_PAD.read(cells, threshold)), images))
    }
}

/// When a pad touches, and for how long it must: the attributes every pad
/// condition has.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct PadAttributes {
    /// A cell above this reading is loaded (the pads' noise is about 3 counts).
    #[attr(unit = "counts", range = (0, 4095), default = 30.0)]
    pub threshold: f64,
    /// Pad force that counts as contact.
    #[attr(unit = "N", range = (0, 100), default = 0.3)]
    pub min_force: f64,
    /// Loaded cells that count as contact.
    #[attr(range = (1, WEISS_CELLS), default = 2)]
    pub min_cells: usize,
    /// Consecutive frames that must agree.
    #[attr(range = (1, 1000), default = 3)]
    pub frames: u32,
}

impl PadAttributes {
    fn touches(&self, r: &PadReading) -> bool {
        r.touches(self.min_force, self.min_cells)
    }
}

/// Whether any pad touches something, debounced: `LOST = false` is
/// `finger_contact` (either pad touches), `LOST = true` is
/// `finger_contact_lost` (neither does).
pub struct PadContact<const LOST: bool> {
    pads: Pads,
    a: PadAttributes,
    debounce: Debounce,
    holds: bool,
}

/// `finger_contact`: either pad touches something.
pub type FingerContact = PadContact<false>;
/// `finger_contact_lost`: neither pad touches anything.
pub type FingerContactLost = PadContact<true>;

impl Component for PadContact<false> {
    const ID: &'static str = "weiss.finger_contact";
    const DOC: &'static str = "Holds once either pad has been touching something for `frames` frames.";
    type Attributes = PadAttributes;
}

impl Component for PadContact<true> {
    const ID: &'static str = "weiss.finger_contact_lost";
    const DOC: &'static str = "Holds once neither pad has touched anything for `frames` frames.";
    type Attributes = PadAttributes;
}

impl<const LOST: bool> TransitionCondition for PadContact<LOST>
where
    PadContact<LOST>: Component<Attributes = PadAttributes>,
{
    const READS: &'static [ChannelId] = PAD_READS;

    fn build(a: PadAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { pads: Pads::new(inputs)?, a, debounce: Debounce::default(), holds: false })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        if let Some(([l, r], _)) = self.pads.fresh(frame, self.a.threshold) {
            let touching = self.a.touches(&l) || self.a.touches(&r);
            self.holds = self.debounce.update(touching != LOST, self.a.frames);
        }
        Ok(self.holds)
    }
}

/// How long and how steady a grasp must be for `weiss.grasp_stable`.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct StableWindow {
    /// How long the grasp must have been steady.
    #[attr(unit = "s", range = (0.005, 5), default = 0.05)]
    pub window_s: f64,
    /// Largest centre-of-pressure motion in the window.
    #[attr(unit = "m", range = (1e-5, 0.02), default = 5e-4)]
    pub max_cop_motion: f64,
    /// Largest relative force change in the window.
    #[attr(range = (0.001, 1), default = 0.15)]
    pub max_force_change: f64,
    /// Largest change of a pad's normalised image in the window (see grasp_lost).
    #[attr(range = (0.005, 1), default = 0.03)]
    pub max_pattern_change: f64,
}

/// `weiss.grasp_stable`'s attributes.
pub type GraspStableAttributes = Flattened<PadAttributes, StableWindow>;

/// `grasp_stable`: both pads in contact with at least `min_force` and
/// `min_cells`, and for the last `window_s` steady against the images at the
/// window's start: neither pad's centre of pressure moved more than
/// `max_cop_motion`, its force by more than `max_force_change` (relative) or
/// its pattern by more than `max_pattern_change`. Anything beyond restarts
/// the window.
pub struct GraspStable {
    pads: Pads,
    a: GraspStableAttributes,
    /// When the window started, and the pads then.
    since: Option<(f64, [PadReading; 2])>,
    images: [PatternReference; 2],
    holds: bool,
}

impl Component for GraspStable {
    const ID: &'static str = "weiss.grasp_stable";
    const DOC: &'static str = "Holds while both pads touch and their centres of pressure, forces and patterns have been steady for `window_s`.";
    type Attributes = GraspStableAttributes;
}

impl TransitionCondition for GraspStable {
    const READS: &'static [ChannelId] = PAD_READS;

    fn build(a: GraspStableAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { pads: Pads::new(inputs)?, a, since: None, images: [PatternReference::default(); 2], holds: false })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.since = None;
        self.holds = false;
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        let Flattened { shared: pad, own: window } = &self.a;
        let Some((now, images)) = self.pads.fresh(frame, pad.threshold) else {
            return Ok(self.holds);
        };
        let stamp = self.pads.last;
        if !now.iter().all(|r| pad.touches(r)) {
            self.since = None;
            self.holds = false;
            return Ok(false);
        }
        let steady = self.since.is_some_and(|(_, then)| {
            then.iter().zip(&now).zip(&self.images).zip(images).all(|(((p, n), image), cells)| {
                let motion = ((p.cop[0] - n.cop[0]).powi(2) + (p.cop[1] - n.cop[1]).powi(2)).sqrt();
                let change = (p.force - n.force).abs() / n.force.max(1e-9);
                let pattern = image.change_read(cells, n);
                motion <= window.max_cop_motion
                    && change <= window.max_force_change
                    && pattern <= window.max_pattern_change
            })
        });
        if !steady {
            // (Re)start the window here.
            self.since = Some((stamp, now));
            for (img, cells) in self.images.iter_mut().zip(images) {
                *img = PatternReference::new(cells, pad.threshold);
            }
        }
        self.holds = self.since.is_some_and(|(t, _)| stamp - t >= window.window_s - 1e-9);
        Ok(self.holds)
    }
}

/// How far a held object may slip before `weiss.grasp_lost` holds.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct SlipLimits {
    /// Largest centre-of-pressure drift of a held object.
    #[attr(unit = "m", range = (1e-4, 0.05), default = 1.5e-3)]
    pub max_drift: f64,
    /// Largest change of a pad's normalised image (0 same, 1 disjoint); a
    /// held bottle stays below 0.015, one sliding 3 mm exceeds 0.06.
    #[attr(range = (0.01, 1), default = 0.05)]
    pub max_pattern_change: f64,
}

/// `weiss.grasp_lost`'s attributes.
pub type GraspLostAttributes = Flattened<PadAttributes, SlipLimits>;

/// `grasp_lost`: the slip signal. Against the pads' images when the state
/// was entered (or when both pads first touched after it): either pad's
/// centre of pressure drifted more than `max_drift`, or either pad's pattern
/// changed by more than `max_pattern_change` (the object's surface sliding
/// over the cells), or either pad lost contact — for `frames` consecutive frames.
pub struct GraspLost {
    pads: Pads,
    a: GraspLostAttributes,
    reference: Option<[PadReading; 2]>,
    images: [PatternReference; 2],
    debounce: Debounce,
    holds: bool,
}

impl Component for GraspLost {
    const ID: &'static str = "weiss.grasp_lost";
    const DOC: &'static str = "Holds when, for `frames` frames, a pad's centre of pressure drifts or its pattern changes against the state's first grasp image, or a pad loses contact.";
    type Attributes = GraspLostAttributes;
}

impl TransitionCondition for GraspLost {
    const READS: &'static [ChannelId] = PAD_READS;

    fn build(a: GraspLostAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            pads: Pads::new(inputs)?,
            a,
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
        let Flattened { shared: pad, own: slip } = &self.a;
        let Some((now, images)) = self.pads.fresh(frame, pad.threshold) else {
            return Ok(self.holds);
        };
        let touching = now.iter().all(|r| pad.touches(r));
        let Some(reference) = self.reference else {
            if touching {
                self.reference = Some(now);
                for (img, cells) in self.images.iter_mut().zip(images) {
                    *img = PatternReference::new(cells, pad.threshold);
                }
            }
            return Ok(false);
        };
        let mut lost = !touching;
        for (i, (r, n)) in reference.iter().zip(&now).enumerate() {
            let drift = ((r.cop[0] - n.cop[0]).powi(2) + (r.cop[1] - n.cop[1]).powi(2)).sqrt();
            let change = self.images[i].change_read(images[i], n);
            lost |= drift > slip.max_drift || change > slip.max_pattern_change;
        }
        self.holds = self.debounce.update(lost, pad.frames);
        Ok(self.holds)
    }
}

/// `melfa.collision`'s attributes.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct CollisionAttributes {
    /// Force beyond the tare that is a collision.
    #[attr(unit = "N", range = (1, 500), default = 25.0)]
    pub force: f64,
    /// Torque beyond the tare that is a collision.
    #[attr(unit = "N·m", range = (0.1, 100), default = 5.0)]
    pub torque: f64,
    /// Consecutive samples that must agree.
    #[attr(range = (1, 100), default = 3)]
    pub samples: u32,
    /// Downward load taken as a carried object: the RV-3SB's 3 kg payload
    /// (assumed) at g plus 2 m/s².
    #[attr(unit = "N", range = (0, 500), default = 3.0 * 11.81)]
    pub payload_allowance: f64,
}

/// `collision`: an unexpected external wrench. The arm's current-residual
/// estimate is tared when the state is entered; beyond the tare, a downward
/// pull of up to `payload_allowance` is a load being carried (an object
/// lifted during the state), not a collision. Any other force beyond
/// `force`, or a torque beyond `torque`, for `samples` consecutive samples
/// is a collision.
pub struct Collision {
    wrench: Input<[f64; 6]>,
    watch: WrenchWatch,
}

impl Component for Collision {
    const ID: &'static str = "melfa.collision";
    const DOC: &'static str = "Holds when the wrench estimate, tared at the state's entry, exceeds `force` or `torque` for `samples` samples.";
    type Attributes = CollisionAttributes;
}

impl TransitionCondition for Collision {
    const READS: &'static [ChannelId] = &[ARM_WRENCH.id()];

    fn build(a: CollisionAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            wrench: inputs.get(ARM_WRENCH)?,
            watch: WrenchWatch::new(a.force, a.torque, a.samples, a.payload_allowance),
        })
    }
    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.watch.reset();
        Ok(())
    }
    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        Ok(match frame.get(&self.wrench) {
            Some(w) => self.watch.observe(frame.stamp_of(&self.wrench), w),
            None => self.watch.holds(),
        })
    }
}

#[cfg(test)]
mod tests {
    //! The conditions fed synthetic frames: noise alone, steady patches,
    //! moving ones, lost ones.

    use eima_plugin_api::ChannelSlot;
    use eima_sim_world::Rng;

    use super::*;
    use crate::spec::{WEISS_COLS, WEISS_FRAME_PERIOD, WEISS_NOISE_COUNTS, WEISS_ROWS};

    const LEFT: ChannelSlot = ChannelSlot { index: 0, offset: 0, len: WEISS_CELLS as u32 };
    const RIGHT: ChannelSlot = ChannelSlot { index: 1, offset: WEISS_CELLS as u32, len: WEISS_CELLS as u32 };

    /// The condition at its default attributes, reading `channels`.
    fn build<T: TransitionCondition>(channels: &[ChannelSlot]) -> T {
        T::build(T::Attributes::defaults().unwrap(), &Inputs::new(T::ID, T::READS, channels)).unwrap()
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
        let mut contact = build::<FingerContact>(&[LEFT, RIGHT]);
        assert_eq!(
            first_hold(&mut contact, 2000, |_| (image(0..0, 0.0, 0.0, &mut rng), image(0..0, 0.0, 0.0, &mut rng))),
            None
        );
        let touched = first_hold(&mut contact, 100, |k| {
            let rows = if k >= 10 { 5..9 } else { 0..0 };
            (image(rows, 300.0, 0.0, &mut rng), image(0..0, 0.0, 0.0, &mut rng))
        });
        assert_eq!(touched, Some(12), "three frames of contact, the first at frame 10");
        let mut lost = build::<FingerContactLost>(&[LEFT, RIGHT]);
        let gone = first_hold(&mut lost, 100, |k| {
            let rows = if k >= 20 { 0..0 } else { 5..9 };
            (image(rows.clone(), 300.0, 0.0, &mut rng), image(rows, 300.0, 0.0, &mut rng))
        });
        assert_eq!(gone, Some(22));
    }

    #[test]
    fn a_steady_grasp_is_stable_and_a_sliding_one_is_not() {
        let mut rng = Rng::new(6);
        let mut stable = build::<GraspStable>(&[LEFT, RIGHT]);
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
        let mut lost = build::<GraspLost>(&[LEFT, RIGHT]);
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
        let mut c = build::<Collision>(&[slot]);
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
