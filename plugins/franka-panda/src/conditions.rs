//! The platform's transition conditions, from what libfranka publishes
//! alone: the hand's width and is_grasped (≈ 30 Hz) and the external wrench
//! estimate (1 kHz, σ 0.5 N noise, a bias drifting by up to 2 N). No
//! tactile sensing: a grasp is felt through the fingers' width and the load
//! the wrench estimate shows, which is why the slip conditions compare with a
//! tare taken at the state's entry, never with an absolute weight.

use eima_plugin_api::{
    Attributes, ChannelId, Component, Input, Inputs, PluginError, Pose, SensorFrame, TickContext, TransitionCondition,
    channels::ARM_POSE,
};
use eima_sensing::{Debounce, WrenchWatch};

use crate::spec::{EXTERNAL_WRENCH, GRAVITY, HAND_IS_GRASPED, HAND_WIDTH};

/// The time constant of the load's low-pass for a settled grasp, s: the
/// estimate's 0.5 N noise falls to about 0.1 N (a 1 kHz one-pole filter).
pub const LOAD_FILTER_S: f64 = 0.02;
/// How [`GraspLost`] follows the load for a slip: a level-and-trend
/// (Holt) filter's gains per 1 kHz sample. A low-pass lags a ramp by its
/// slope times its time constant — on a lift's shear ramp of 300–400 N/s,
/// a 5 ms one-pole took 1.5–2 N off a static peak of 8–12 N, most of the
/// 25 % fall it must see; the trend term follows the ramp without that lag,
/// at about the same noise.
pub const SLIP_FILTER_GAINS: [f64; 2] = [0.3, 0.03];
/// The time constant of [`GraspLost`]'s low-pass of the tool's vertical
/// acceleration, s (from second differences of its pose).
pub const VERTICAL_FILTER_S: f64 = 0.005;
/// The longest window [`GraspLost`]'s peak looks back over, wrench samples.
pub const MAX_PEAK_WINDOW: usize = 128;

/// How a [`Load`] is filtered.
#[derive(Debug, Clone, Copy)]
pub enum LoadFilter {
    /// A one-pole low-pass of this time constant, s.
    LowPass(f64),
    /// A level-and-trend filter of these gains per sample.
    Tracking([f64; 2]),
}

/// The load along gravity the wrench estimate shows (−F_z of the estimate,
/// base axes: a held object's weight pulls the tool down), filtered.
#[derive(Debug, Clone, Copy)]
pub struct Load {
    input: Input<[f64; 6]>,
    filter: LoadFilter,
    last: f64,
    trend: f64,
    /// The filtered load, N (NaN before the first sample).
    pub value: f64,
}

impl Load {
    fn new(inputs: &Inputs<'_>, filter: LoadFilter) -> Result<Self, PluginError> {
        Ok(Self { input: inputs.get(EXTERNAL_WRENCH)?, filter, last: f64::NAN, trend: 0.0, value: f64::NAN })
    }

    fn reset(&mut self) {
        self.last = f64::NAN;
        self.trend = 0.0;
        self.value = f64::NAN;
    }

    /// Takes a new sample, if any; whether one arrived.
    fn update(&mut self, frame: &SensorFrame<'_>, dt: f64) -> bool {
        let stamp = frame.stamp_of(&self.input);
        if !stamp.is_finite() || stamp == self.last {
            return false;
        }
        self.last = stamp;
        let Some(w) = frame.get(&self.input) else { return false };
        let load = -w[2];
        if !load.is_finite() {
            return false; // no measurement (the runtime stops a driver that publishes one)
        }
        if self.value.is_nan() {
            self.value = load;
            return true;
        }
        match self.filter {
            LoadFilter::LowPass(tau) => self.value += (load - self.value) * (dt / tau).min(1.0),
            LoadFilter::Tracking([level, trend]) => {
                let before = self.value;
                self.value = level * load + (1.0 - level) * (self.value + self.trend);
                self.trend = trend * (self.value - before) + (1.0 - trend) * self.trend;
            }
        }
        true
    }
}

/// The hand's state, the last stamp seen.
#[derive(Debug, Clone, Copy)]
struct HandState {
    width: Input<f64>,
    grasped: Input<f64>,
    last: f64,
}

impl HandState {
    fn new(inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { width: inputs.get(HAND_WIDTH)?, grasped: inputs.get(HAND_IS_GRASPED)?, last: f64::NAN })
    }

    /// A new hand state (width, grasped), if one arrived.
    fn fresh(&mut self, frame: &SensorFrame<'_>) -> Option<(f64, bool)> {
        let stamp = frame.stamp_of(&self.width);
        if !stamp.is_finite() || stamp == self.last {
            return None;
        }
        self.last = stamp;
        Some((frame.get(&self.width)?, frame.get(&self.grasped)? > 0.5))
    }
}

/// `franka_hand.grasp_stable`'s attributes.
#[derive(Attributes, Clone, Debug)]
pub struct GraspStableAttributes {
    /// How long the width and the load must stay steady.
    #[attr(unit = "s", range = (0.01, 5), default = 0.15)]
    pub window_s: f64,
    /// Width change that is not steady.
    #[attr(unit = "m", range = (1e-5, 0.01), default = 5e-4)]
    pub width_tolerance: f64,
    /// Change of the (filtered) load that is not settled.
    #[attr(unit = "N", range = (0.05, 20), default = 0.6)]
    pub load_tolerance: f64,
}

/// `grasp_stable`: the hand says grasped, its width has stayed within
/// `width_tolerance` and the load within `load_tolerance` for `window_s`.
pub struct GraspStable {
    a: GraspStableAttributes,
    hand: HandState,
    load: Load,
    grasped: bool,
    reference: (f64, f64, f64),
}

impl Component for GraspStable {
    const ID: &'static str = "franka_hand.grasp_stable";
    const DOC: &'static str =
        "The hand says grasped, with a steady width and a settled load (the external wrench along gravity).";
    type Attributes = GraspStableAttributes;
}

impl TransitionCondition for GraspStable {
    const READS: &'static [ChannelId] = &[HAND_WIDTH.id(), HAND_IS_GRASPED.id(), EXTERNAL_WRENCH.id()];

    fn build(a: GraspStableAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            a,
            hand: HandState::new(inputs)?,
            load: Load::new(inputs, LoadFilter::LowPass(LOAD_FILTER_S))?,
            grasped: false,
            reference: (f64::NAN, f64::NAN, 0.0),
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.hand.last = f64::NAN;
        self.load.reset();
        self.grasped = false;
        self.reference = (f64::NAN, f64::NAN, 0.0);
        Ok(())
    }

    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        let now = ctx.state_time_s;
        self.load.update(frame, ctx.dt_s);
        let (rw, rl, since) = self.reference;
        let mut width = rw;
        if let Some((w, g)) = self.hand.fresh(frame) {
            self.grasped = g;
            width = w;
        }
        let load = self.load.value;
        // (NaN, before the first samples, is never steady.)
        let steady = |d: f64, tolerance: f64| d.abs().partial_cmp(&tolerance).is_some_and(|o| o.is_le());
        let moved = !steady(width - rw, self.a.width_tolerance) || !steady(load - rl, self.a.load_tolerance);
        if moved {
            self.reference = (width, load, now);
            return Ok(false);
        }
        Ok(self.grasped && now - since >= self.a.window_s)
    }
}

/// `franka_hand.grasp_lost`'s attributes.
#[derive(Attributes, Clone, Debug)]
pub struct GraspLostAttributes {
    /// The width closing this far below its value at the state's entry: the fingers passed the object.
    #[attr(unit = "m", range = (1e-4, 0.05), default = 4e-3)]
    pub width_drop: f64,
    /// The apparent mass (the tared load over g plus the tool's vertical
    /// acceleration) falling by this fraction of its peak over the last
    /// `window` samples while the tool rises: static friction giving way to
    /// kinetic (≈ 25 % at μk/μs = 0.75, less what the filter's lag takes
    /// off the peak, and less a/g again once the lift stops accelerating:
    /// a sliding object's load is 2μ_kF whatever the acceleration).
    #[attr(range = (0.02, 0.9), default = 0.08)]
    pub load_drop: f64,
    /// The least fall of the load itself that counts, N: beyond the filtered
    /// estimate's spread (its peak-to-trough over a window is about 0.8 N),
    /// so a light object's noise is never a slip.
    #[attr(unit = "N", range = (0.05, 20), default = 0.8)]
    pub min_drop: f64,
    /// The peak load below which a drop is not judged, N.
    #[attr(unit = "N", range = (0.1, 50), default = 1.5)]
    pub min_load: f64,
    /// How far back the peak is taken, wrench samples (at most 128): long
    /// enough to span the fall from the static peak, short enough that
    /// the estimate's drift (≤ 0.7 N/s) does not count.
    #[attr(range = (2, 128), default = 80)]
    pub window: u32,
    /// The tool's upward speed from which it counts as rising.
    #[attr(unit = "m/s", range = (1e-4, 1), default = 0.01)]
    pub rising_speed: f64,
    /// Consecutive wrench samples the drop must last: a slip's fall lasts
    /// while it slides, the filtered noise's dips a few ms.
    #[attr(range = (1, 1000), default = 25)]
    pub samples: u32,
}

/// The tool's vertical motion from its pose samples: a low-passed
/// acceleration (second differences, [`VERTICAL_FILTER_S`]).
#[derive(Debug, Clone, Copy)]
struct Vertical {
    last: (f64, f64, f64),
    acceleration: f64,
}

impl Vertical {
    const NONE: Self = Self { last: (f64::NAN, f64::NAN, f64::NAN), acceleration: 0.0 };

    fn update(&mut self, t: f64, z: f64, tau: f64) {
        if !(t.is_finite() && z.is_finite()) {
            return;
        }
        let (t0, z0, v0) = self.last;
        if t0.is_nan() {
            self.last = (t, z, f64::NAN);
            return;
        }
        let dt = t - t0;
        if dt <= 0.0 {
            return;
        }
        let v = (z - z0) / dt;
        if !v0.is_nan() {
            self.acceleration += ((v - v0) / dt - self.acceleration) * (dt / tau).min(1.0);
        }
        self.last = (t, z, v);
    }
}

/// `grasp_lost`, measured against what the state's entry found: the hand
/// no longer says grasped, or its width closed past the object by
/// `width_drop`, or, while the tool rises, the apparent mass the load
/// shows (tared at the entry: the estimate's drift makes absolute loads
/// meaningless; divided by g plus the tool's vertical acceleration, so a
/// lift that stops accelerating is no drop) fell by `load_drop` of its
/// recent peak and by at least `min_drop`. A load's size alone is never
/// judged: a 3× bottle sliding loads the hand with 2μkF, as much as a 1.5×
/// bottle that holds, and a light object that holds reads below its
/// believed weight.
pub struct GraspLost {
    a: GraspLostAttributes,
    hand: HandState,
    load: Load,
    pose: Input<Pose>,
    tare: f64,
    /// The apparent masses of the last `window` wrench samples, a ring.
    recent: [f64; MAX_PEAK_WINDOW],
    next: usize,
    entry_width: f64,
    was_grasped: bool,
    last_z: (f64, f64),
    vertical: Vertical,
    rising: bool,
    debounce: Debounce,
    holds: bool,
}

impl Component for GraspLost {
    const ID: &'static str = "franka_hand.grasp_lost";
    const DOC: &'static str = "The hand no longer grasps, the width closed past the object, or the apparent mass the load shows fell from its recent peak while lifting.";
    type Attributes = GraspLostAttributes;
}

impl GraspLost {
    /// Whether the latest load sample shows the static peak given way.
    fn load_dropped(&mut self) -> bool {
        if self.tare.is_nan() {
            self.tare = self.load.value;
        }
        let g = GRAVITY + self.vertical.acceleration;
        let apparent = (self.load.value - self.tare) / g.max(1.0);
        let window = (self.a.window as usize).min(MAX_PEAK_WINDOW);
        let peak = self.recent[..window].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        self.recent[self.next % window] = apparent;
        self.next = (self.next + 1) % window;
        let fall = (peak - apparent) * g;
        self.rising
            && peak * g > self.a.min_load
            && apparent < (1.0 - self.a.load_drop) * peak
            && fall > self.a.min_drop
    }
}

impl TransitionCondition for GraspLost {
    const READS: &'static [ChannelId] = &[HAND_WIDTH.id(), HAND_IS_GRASPED.id(), EXTERNAL_WRENCH.id(), ARM_POSE.id()];

    fn build(a: GraspLostAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            a,
            hand: HandState::new(inputs)?,
            load: Load::new(inputs, LoadFilter::Tracking(SLIP_FILTER_GAINS))?,
            pose: inputs.get(ARM_POSE)?,
            tare: f64::NAN,
            recent: [f64::NEG_INFINITY; MAX_PEAK_WINDOW],
            next: 0,
            entry_width: f64::NAN,
            was_grasped: false,
            last_z: (f64::NAN, f64::NAN),
            vertical: Vertical::NONE,
            rising: false,
            debounce: Debounce::default(),
            holds: false,
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.hand.last = f64::NAN;
        self.load.reset();
        self.tare = f64::NAN;
        self.recent = [f64::NEG_INFINITY; MAX_PEAK_WINDOW];
        self.next = 0;
        self.entry_width = f64::NAN;
        self.was_grasped = false;
        self.last_z = (f64::NAN, f64::NAN);
        self.vertical = Vertical::NONE;
        self.rising = false;
        self.debounce = Debounce::default();
        self.holds = false;
        Ok(())
    }

    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        if let Some((w, g)) = self.hand.fresh(frame) {
            if self.entry_width.is_nan() {
                self.entry_width = w;
                self.was_grasped = g;
            }
            if (self.was_grasped && !g) || w < self.entry_width - self.a.width_drop {
                self.holds = true;
            }
        }
        // The tool's upward speed over 20 ms, and its vertical acceleration.
        let t = ctx.state_time_s;
        if let Some(p) = frame.get(&self.pose) {
            self.vertical.update(frame.stamp_of(&self.pose), p.position[2], VERTICAL_FILTER_S);
            let (t0, z0) = self.last_z;
            if t0.is_nan() {
                self.last_z = (t, p.position[2]);
            } else if t - t0 >= 0.02 {
                self.rising = (p.position[2] - z0) / (t - t0) > self.a.rising_speed;
                self.last_z = (t, p.position[2]);
            }
        }
        if self.load.update(frame, ctx.dt_s) {
            let dropped = self.load_dropped();
            if self.debounce.update(dropped, self.a.samples) {
                self.holds = true;
            }
        }
        Ok(self.holds)
    }
}

/// How many consecutive hand states must agree.
#[derive(Attributes, Clone, Debug)]
pub struct SamplesAttributes {
    /// Consecutive hand states that must agree.
    #[attr(range = (1, 30), default = 2)]
    pub samples: u32,
}

/// `finger_contact`: the fingers hold something (the hand says grasped).
pub struct FingerContact {
    hand: HandState,
    samples: u32,
    debounce: Debounce,
    holds: bool,
}

/// `finger_contact_lost`: the fingers hold nothing (the hand says not grasped).
pub struct FingerContactLost(FingerContact);

impl Component for FingerContact {
    const ID: &'static str = "franka_hand.finger_contact";
    const DOC: &'static str = "The fingers hold something: the hand says grasped for `samples` states.";
    type Attributes = SamplesAttributes;
}

impl Component for FingerContactLost {
    const ID: &'static str = "franka_hand.finger_contact_lost";
    const DOC: &'static str = "The fingers hold nothing: the hand says not grasped for `samples` states.";
    type Attributes = SamplesAttributes;
}

impl FingerContact {
    fn observe(&mut self, frame: &SensorFrame<'_>, want: bool) -> bool {
        if let Some((_, g)) = self.hand.fresh(frame) {
            self.holds = self.debounce.update(g == want, self.samples);
        }
        self.holds
    }

    fn restart(&mut self) {
        self.hand.last = f64::NAN;
        self.debounce = Debounce::default();
        self.holds = false;
    }
}

impl TransitionCondition for FingerContact {
    const READS: &'static [ChannelId] = &[HAND_WIDTH.id(), HAND_IS_GRASPED.id()];

    fn build(a: SamplesAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { hand: HandState::new(inputs)?, samples: a.samples, debounce: Debounce::default(), holds: false })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.restart();
        Ok(())
    }

    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        Ok(self.observe(frame, true))
    }
}

impl TransitionCondition for FingerContactLost {
    const READS: &'static [ChannelId] = FingerContact::READS;

    fn build(a: SamplesAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        FingerContact::build(a, inputs).map(Self)
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.0.restart();
        Ok(())
    }

    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        Ok(self.0.observe(frame, false))
    }
}

/// `franka.collision`'s attributes.
#[derive(Attributes, Clone, Debug)]
pub struct CollisionAttributes {
    /// Force beyond the tare at the state's entry that is a collision.
    #[attr(unit = "N", range = (1, 200), default = 8.0)]
    pub force: f64,
    /// Torque beyond the tare that is a collision.
    #[attr(unit = "N·m", range = (0.1, 50), default = 2.0)]
    pub torque: f64,
    /// Pull along −z taken as a carried load.
    #[attr(unit = "N", range = (0, 100), default = 30.0)]
    pub payload_allowance: f64,
    /// Consecutive 1 ms samples that must agree.
    #[attr(range = (1, 1000), default = 20)]
    pub samples: u32,
}

/// `collision`: the external wrench estimate beyond its tare at the state's
/// entry (a carried load along −z allowed), debounced over `samples`. Not
/// libfranka's `cartesian_collision` flags: they compare the absolute
/// estimate, a carried load and the drift included, so a heavy object that
/// holds (2 kg: 20 N) would read as a collision.
pub struct Collision {
    watch: WrenchWatch,
    wrench: Input<[f64; 6]>,
}

impl Component for Collision {
    const ID: &'static str = "franka.collision";
    const DOC: &'static str =
        "The external wrench estimate beyond its tare at the state's entry (a carried load allowed).";
    type Attributes = CollisionAttributes;
}

impl TransitionCondition for Collision {
    const READS: &'static [ChannelId] = &[EXTERNAL_WRENCH.id()];

    fn build(a: CollisionAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            watch: WrenchWatch::new(a.force, a.torque, a.samples, a.payload_allowance),
            wrench: inputs.get(EXTERNAL_WRENCH)?,
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.watch.reset();
        Ok(())
    }

    fn check(&mut self, frame: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
        let stamp = frame.stamp_of(&self.wrench);
        Ok(match frame.get(&self.wrench) {
            Some(w) => self.watch.observe(stamp, w),
            None => self.watch.holds(),
        })
    }
}
