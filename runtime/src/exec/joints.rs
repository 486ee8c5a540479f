//! The arm's joints over a run (the report's `joints` and `arm`): each
//! joint's range and fastest speed, from the `arm.joints` channel, in room
//! reserved at start-up so that recording a tick allocates nothing.

use eima_plugin_api::{AttrValue, AttributeSet, ChannelSlot, Pose, SensorFrame};

use super::report::{ArmSummary, JointSummary, PoseFrame, ReportPose};

/// The channel of the arm's joint positions (N values, rad).
pub const JOINTS_CHANNEL: &str = eima_plugin_api::channels::ARM_JOINTS.name;
/// The channel of the arm's flange pose in the robot's base frame (7 values).
pub const FLANGE_CHANNEL: &str = eima_plugin_api::channels::ARM_FLANGE_POSE.name;

/// The driver's declared limits, each as long as the joint vector.
#[derive(Debug, Clone, Default)]
pub(super) struct JointLimits {
    pub min: Option<Vec<f64>>,
    pub max: Option<Vec<f64>>,
    pub speed: Option<Vec<f64>>,
}

impl JointLimits {
    /// Reads `joint_min`, `joint_max` and `joint_max_speed` from a driver's
    /// resolved attributes; one that is missing or not `n` long is `None`.
    pub fn from_attributes(attributes: &AttributeSet, n: usize, driver: &str) -> Self {
        let get = |name: &str| {
            let v = attributes.get(name).and_then(AttrValue::as_vector).map(<[f64]>::to_vec);
            match v {
                Some(v) if v.len() == n => Some(v),
                Some(v) => {
                    tracing::warn!("driver `{driver}`: `{name}` has {} values for {n} joints; ignored", v.len());
                    None
                }
                None => {
                    tracing::warn!("driver `{driver}` provides `{JOINTS_CHANNEL}` but no vector attribute `{name}`");
                    None
                }
            }
        };
        Self { min: get("joint_min"), max: get("joint_max"), speed: get("joint_max_speed") }
    }
}

/// Running figures of the joints.
pub(super) struct JointStats {
    slot: ChannelSlot,
    flange: Option<ChannelSlot>,
    limits: JointLimits,
    min: Vec<f64>,
    max: Vec<f64>,
    max_speed: Vec<f64>,
    last: Vec<f64>,
    last_stamp: f64,
}

impl JointStats {
    pub fn new(slot: ChannelSlot, flange: Option<ChannelSlot>, limits: JointLimits) -> Self {
        let n = slot.len as usize;
        Self {
            slot,
            flange,
            limits,
            min: vec![f64::INFINITY; n],
            max: vec![f64::NEG_INFINITY; n],
            max_speed: vec![0.0; n],
            last: vec![0.0; n],
            last_stamp: f64::NAN,
        }
    }

    /// Takes this tick's sample into account. Allocates nothing. A sample
    /// with the stamp of the last one is the same sample: it gives no speed.
    #[inline]
    pub fn record(&mut self, frame: &SensorFrame<'_>) {
        let stamp = frame.stamp(self.slot);
        if stamp.is_nan() {
            return;
        }
        let q = frame.read(self.slot);
        if q.len() != self.last.len() {
            return;
        }
        let dt = stamp - self.last_stamp; // NaN before the first sample
        let speed = dt > 0.0;
        for (i, &x) in q.iter().enumerate() {
            // f64::min/max ignore a NaN sample.
            self.min[i] = self.min[i].min(x);
            self.max[i] = self.max[i].max(x);
            if speed {
                self.max_speed[i] = self.max_speed[i].max(((x - self.last[i]) / dt).abs());
            }
        }
        if stamp != self.last_stamp {
            self.last.copy_from_slice(q);
            self.last_stamp = stamp;
        }
    }

    /// The first joint of the latest sample within 0.01 rad of a declared
    /// limit: its index, the limit, and whether it is the upper one.
    pub fn at_limit(&self, frame: &SensorFrame<'_>) -> Option<(usize, f64, bool)> {
        const NEAR: f64 = 0.01;
        let q = frame.read(self.slot);
        let (min, max) = (self.limits.min.as_deref()?, self.limits.max.as_deref()?);
        q.iter().enumerate().find_map(|(i, &x)| {
            if x >= max[i] - NEAR {
                Some((i, max[i], true))
            } else if x <= min[i] + NEAR {
                Some((i, min[i], false))
            } else {
                None
            }
        })
    }

    /// The report's `joints`, and its `arm` if a sample ever came.
    pub fn summary(&self, frame: &SensorFrame<'_>) -> (Vec<JointSummary>, Option<ArmSummary>) {
        let at = |v: &Option<Vec<f64>>, i: usize| v.as_ref().map(|v| v[i]);
        let finite = |x: f64| x.is_finite().then_some(x);
        let joints = (0..self.min.len())
            .map(|i| JointSummary {
                name: format!("J{}", i + 1),
                min: finite(self.min[i]),
                max: finite(self.max[i]),
                max_speed: self.max_speed[i],
                limit_min: at(&self.limits.min, i),
                limit_max: at(&self.limits.max, i),
                speed_limit: at(&self.limits.speed, i),
            })
            .collect();
        let arm = (!frame.stamp(self.slot).is_nan()).then(|| ArmSummary {
            final_joints: frame.read(self.slot).to_vec(),
            final_flange_pose: self
                .flange
                .filter(|s| !frame.stamp(*s).is_nan())
                .and_then(|s| Pose::from_slice(frame.read(s)))
                .map(|p| ReportPose::new(PoseFrame::Base, p)),
        });
        (joints, arm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_and_speed_over_distinct_stamps() {
        let slot = ChannelSlot { index: 0, offset: 0, len: 2 };
        let mut stats = JointStats::new(slot, None, JointLimits::default());
        let samples = [(0.0, [0.0, 1.0]), (0.0, [0.0, 1.0]), (0.5, [0.5, 0.0]), (0.5, [0.5, 0.0]), (1.0, [-0.5, 0.5])];
        for (t, q) in samples {
            let stamps = [t];
            stats.record(&SensorFrame::new(&q, &stamps));
        }
        let q = [-0.5, 0.5];
        let (joints, arm) = stats.summary(&SensorFrame::new(&q, &[1.0]));
        assert_eq!(joints[0].name, "J1");
        assert_eq!((joints[0].min, joints[0].max), (Some(-0.5), Some(0.5)));
        assert_eq!((joints[1].min, joints[1].max), (Some(0.0), Some(1.0)));
        // J1: 0 → 0.5 in 0.5 s (1 rad/s), then 0.5 → -0.5 in 0.5 s (2 rad/s).
        assert!((joints[0].max_speed - 2.0).abs() < 1e-12, "{joints:?}");
        assert!((joints[1].max_speed - 2.0).abs() < 1e-12, "{joints:?}");
        assert_eq!(joints[0].limit_min, None);
        assert_eq!(arm.unwrap().final_joints, vec![-0.5, 0.5]);
    }

    #[test]
    fn no_sample_no_arm() {
        let slot = ChannelSlot { index: 0, offset: 0, len: 1 };
        let stats = JointStats::new(slot, None, JointLimits::default());
        let (joints, arm) = stats.summary(&SensorFrame::new(&[0.0], &[f64::NAN]));
        assert_eq!(joints[0].min, None);
        assert!(arm.is_none());
    }
}
