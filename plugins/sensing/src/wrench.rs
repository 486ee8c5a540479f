//! Watching an external wrench for collisions.

use crate::tactile::Debounce;

/// Watches a wrench (force N, torque N·m) for a collision: against the
/// first sample after [`reset`](Self::reset) (a state's entry), a pull of
/// up to `payload_allowance` along −z (a carried object lifted during the
/// state; z is the axis along which the sensor sees the payload's weight) is
/// expected; any other force beyond `force`, or torque beyond `torque`, for
/// `samples` consecutive samples is a collision.
#[derive(Debug, Clone, Copy)]
pub struct WrenchWatch {
    /// Force beyond the tare that is a collision, N.
    pub force: f64,
    /// Torque beyond the tare that is a collision, N·m.
    pub torque: f64,
    /// Consecutive samples that must agree.
    pub samples: u32,
    /// Pull along −z taken as a carried load, N.
    pub payload_allowance: f64,
    tare: Option<[f64; 6]>,
    debounce: Debounce,
    holds: bool,
    last_stamp: f64,
}

impl WrenchWatch {
    /// A watch with these thresholds.
    pub fn new(force: f64, torque: f64, samples: u32, payload_allowance: f64) -> Self {
        Self {
            force,
            torque,
            samples,
            payload_allowance,
            tare: None,
            debounce: Debounce::default(),
            holds: false,
            last_stamp: f64::NAN,
        }
    }

    /// Forgets the tare (a state was entered).
    pub fn reset(&mut self) {
        self.tare = None;
        self.debounce = Debounce::default();
        self.holds = false;
    }

    /// Records one new sample; whether it is a collision.
    pub fn update(&mut self, w: &[f64; 6]) -> bool {
        let Some(tare) = self.tare else {
            self.tare = Some(*w);
            return false;
        };
        let d = [0, 1, 2, 3, 4, 5].map(|i| w[i] - tare[i]);
        let carried = d[2].clamp(-self.payload_allowance, 0.0);
        let force = (d[0] * d[0] + d[1] * d[1] + (d[2] - carried) * (d[2] - carried)).sqrt();
        let torque = (d[3] * d[3] + d[4] * d[4] + d[5] * d[5]).sqrt();
        self.holds = self.debounce.update(force > self.force || torque > self.torque, self.samples);
        self.holds
    }

    /// Looks at a wrench channel's latest sample (its stamp and six values):
    /// a new one is recorded ([`update`](Self::update)), a repeated or
    /// missing one changes nothing. Whether there is a collision.
    pub fn observe(&mut self, stamp: f64, values: &[f64]) -> bool {
        if !stamp.is_finite() || stamp == self.last_stamp {
            return self.holds;
        }
        self.last_stamp = stamp;
        match values.get(..6) {
            Some(v) => {
                let mut w = [0.0; 6];
                w.copy_from_slice(v);
                self.update(&w)
            }
            None => self.holds,
        }
    }

    /// Whether the last sample was (the end of) a collision.
    pub fn holds(&self) -> bool {
        self.holds
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_carried_load_is_expected_and_a_push_is_not() {
        let mut w = WrenchWatch::new(25.0, 3.0, 3, 35.0);
        assert!(!w.update(&[0.0; 6]), "the tare");
        for _ in 0..10 {
            assert!(!w.update(&[0.0, 0.0, -30.0, 0.0, 0.0, 0.0]), "a 3 kg object lifted");
        }
        assert!(!w.update(&[0.0, 0.0, 30.0, 0.0, 0.0, 0.0]), "one sample is not enough");
        assert!(!w.update(&[0.0, 0.0, 30.0, 0.0, 0.0, 0.0]));
        assert!(w.update(&[0.0, 0.0, 30.0, 0.0, 0.0, 0.0]), "pushed up for three samples");
        w.reset();
        assert!(!w.update(&[0.0, 0.0, 30.0, 0.0, 0.0, 0.0]), "a new tare");
    }
}
