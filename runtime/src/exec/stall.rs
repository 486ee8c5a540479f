//! Seeing that the arm is stuck: commanded to move, it does not.
//!
//! An arm that cannot reach a target — a joint pressed against its limit,
//! a singularity — stops moving while its controller keeps commanding it;
//! without this the run would only say so when the state's timeout fires,
//! many seconds later. Over blocks of [`BLOCK_S`] the watch adds up the
//! path the safety-filtered commands asked the tool centre point to travel
//! (linear and angular) and the path `arm.pose` shows it travelled; when
//! the arm moved less than a fifth of what was asked in two blocks running,
//! while at least 2 mm (or 0.02 rad) was asked each time, the arm is
//! stalled. The run ends as a failure at that moment, its report saying
//! where and what blocks: a joint at its limit (from `arm.joints` and the
//! limits the driver declares), or, with every joint clear of its limits,
//! a singularity or the arm's reach. Allocation-free; nothing runs without
//! an `arm.pose` channel.

use eima_plugin_api::{ChannelSlot, Pose, SensorFrame, Twist};

use super::joints::JointStats;

/// The length of one block, s.
pub(crate) const BLOCK_S: f64 = 0.25;
/// The least path asked in a block for it to count, m and rad.
const ASKED: (f64, f64) = (2e-3, 0.02);
/// The share of the asked path below which the arm did not follow.
const FOLLOWED: f64 = 0.2;

/// The running sums of one block.
#[derive(Debug, Default, Clone, Copy)]
struct Block {
    asked: (f64, f64),
    moved: (f64, f64),
}

impl Block {
    /// Whether the arm failed to follow in this block.
    fn stalled(&self) -> bool {
        let linear = self.asked.0 >= ASKED.0 && self.moved.0 < FOLLOWED * self.asked.0;
        let angular = self.asked.1 >= ASKED.1 && self.moved.1 < FOLLOWED * self.asked.1;
        linear || angular
    }
}

/// The watch over one run.
pub(crate) struct StallWatch {
    pose: ChannelSlot,
    block: Block,
    block_start: f64,
    /// Blocks in a row in which the arm did not follow.
    stalled_blocks: u32,
    last: Option<(f64, [f64; 3], [f64; 4])>,
}

impl StallWatch {
    pub fn new(pose: ChannelSlot) -> Self {
        Self { pose, block: Block::default(), block_start: 0.0, stalled_blocks: 0, last: None }
    }

    /// Restarts the watch (a state was entered: what it asks is new).
    pub fn restart(&mut self, time_s: f64) {
        self.block = Block::default();
        self.block_start = time_s;
        self.stalled_blocks = 0;
    }

    /// Takes a tick: the twist sent to the arm for the next `dt` and the
    /// frame. Whether the arm is stalled.
    #[inline]
    pub fn tick(&mut self, time_s: f64, dt: f64, sent: &Twist, frame: &SensorFrame<'_>) -> bool {
        let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        self.block.asked.0 += norm(&sent.linear) * dt;
        self.block.asked.1 += norm(&sent.angular) * dt;
        let stamp = frame.stamp(self.pose);
        if let Some(p) = Pose::from_slice(frame.read(self.pose)).filter(|_| !stamp.is_nan()) {
            if let Some((s, position, orientation)) = self.last
                && s != stamp
            {
                let d = [p.position[0] - position[0], p.position[1] - position[1], p.position[2] - position[2]];
                self.block.moved.0 += norm(&d);
                let dot = (0..4).map(|i| p.orientation[i] * orientation[i]).sum::<f64>().abs().min(1.0);
                self.block.moved.1 += 2.0 * dot.acos();
            }
            self.last = Some((stamp, p.position, p.orientation));
        }
        if time_s - self.block_start + 1e-9 < BLOCK_S {
            return false;
        }
        self.stalled_blocks = if self.block.stalled() { self.stalled_blocks + 1 } else { 0 };
        self.block = Block::default();
        self.block_start = time_s;
        self.stalled_blocks >= 2
    }
}

/// What blocks a stalled arm, in words (off the tick: the run is ending).
pub(crate) fn what_blocks(joints: Option<&JointStats>, frame: &SensorFrame<'_>) -> String {
    match joints.and_then(|j| j.at_limit(frame)) {
        Some((i, limit, upper)) => format!(
            "joint J{} is at its {} limit ({limit:.4} rad) and the motion presses into it",
            i + 1,
            if upper { "upper" } else { "lower" }
        ),
        None => "every joint is clear of its limits: a singularity, or the arm's reach, blocks the motion".to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame<'a>(data: &'a [f64], stamps: &'a [f64]) -> SensorFrame<'a> {
        SensorFrame::new(data, stamps)
    }

    #[test]
    fn an_arm_that_follows_is_not_stalled_and_one_that_stops_is_after_two_blocks() {
        let slot = ChannelSlot { index: 0, offset: 0, len: 7 };
        let mut w = StallWatch::new(slot);
        let go = Twist { linear: [0.1, 0.0, 0.0], angular: [0.0; 3] };
        let dt = 0.001;
        let mut x = 0.0;
        for k in 0..2000 {
            let t = k as f64 * dt;
            assert!(!w.tick(t, dt, &go, &frame(&[x, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0], &[t])), "following, at {t} s");
            x += 0.1 * dt;
        }
        // It stops where it is; the command goes on.
        let mut stalled_at = None;
        for k in 2000..4000 {
            let t = k as f64 * dt;
            if w.tick(t, dt, &go, &frame(&[x, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0], &[t])) {
                stalled_at = Some(t);
                break;
            }
        }
        let at = stalled_at.expect("never stalled");
        assert!((2.0 + BLOCK_S..=2.0 + 3.0 * BLOCK_S).contains(&at), "stalled at {at} s");
        // Holding still is not a stall.
        w.restart(4.0);
        for k in 4000..6000 {
            let t = k as f64 * dt;
            assert!(!w.tick(t, dt, &Twist::ZERO, &frame(&[x, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0], &[t])));
        }
    }
}
