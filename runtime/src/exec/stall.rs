//! Seeing that the arm is stuck: commanded to move, it does not.
//!
//! An arm that cannot reach a target — a joint pressed against its limit,
//! a singularity — stops moving while its controller keeps commanding it;
//! without this the run would only say so when the state's timeout fires,
//! many seconds later. Over blocks of [`BLOCK_S`] the watch adds up the
//! displacement the safety-filtered commands asked of the tool centre
//! point (the sum of twist × dt, linear and angular) and compares it with
//! the displacement `arm.pose` shows over the block; when the arm moved
//! less than a fifth of what was asked in two blocks running, while at
//! least 2 mm (or 0.02 rad) was asked each time, the arm is stalled. The
//! run ends as a failure at that moment, its report saying where and what
//! blocks: a joint at its limit (from `arm.joints` and the limits the
//! driver declares), or, with every joint clear of its limits,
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

/// The watch over one run.
pub(crate) struct StallWatch {
    pose: ChannelSlot,
    /// What the commands asked over the block: a displacement, m, and a
    /// rotation vector, rad (small steps add up).
    asked: ([f64; 3], [f64; 3]),
    /// The pose at the block's start.
    from: Option<Pose>,
    block_start: f64,
    /// Blocks in a row in which the arm did not follow.
    stalled_blocks: u32,
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl StallWatch {
    pub fn new(pose: ChannelSlot) -> Self {
        Self { pose, asked: ([0.0; 3], [0.0; 3]), from: None, block_start: 0.0, stalled_blocks: 0 }
    }

    /// Restarts the watch (a state was entered: what it asks is new).
    pub fn restart(&mut self, time_s: f64) {
        self.asked = ([0.0; 3], [0.0; 3]);
        self.from = None;
        self.block_start = time_s;
        self.stalled_blocks = 0;
    }

    /// Takes a tick: the twist sent to the arm for the next `dt` and the
    /// frame. Whether the arm is stalled.
    #[inline]
    pub fn tick(&mut self, time_s: f64, dt: f64, sent: &Twist, frame: &SensorFrame<'_>) -> bool {
        for i in 0..3 {
            self.asked.0[i] += sent.linear[i] * dt;
            self.asked.1[i] += sent.angular[i] * dt;
        }
        if time_s - self.block_start + 1e-9 < BLOCK_S {
            return false;
        }
        // The block is over: what the arm did, against what was asked.
        let now = Pose::from_slice(frame.read(self.pose)).filter(|_| !frame.stamp(self.pose).is_nan());
        let stalled = match (self.from, now) {
            (Some(a), Some(b)) => {
                let d = [b.position[0] - a.position[0], b.position[1] - a.position[1], b.position[2] - a.position[2]];
                let dot = (0..4).map(|i| a.orientation[i] * b.orientation[i]).sum::<f64>().abs().min(1.0);
                let (moved, turned) = (norm(&d), 2.0 * dot.acos());
                let (asked, asked_turn) = (norm(&self.asked.0), norm(&self.asked.1));
                (asked >= ASKED.0 && moved < FOLLOWED * asked)
                    || (asked_turn >= ASKED.1 && turned < FOLLOWED * asked_turn)
            }
            _ => false,
        };
        self.stalled_blocks = if stalled { self.stalled_blocks + 1 } else { 0 };
        self.asked = ([0.0; 3], [0.0; 3]);
        self.from = now;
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
