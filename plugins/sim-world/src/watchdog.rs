//! The command watchdog of a simulated arm, as the driver contract asks of
//! every driver (plugin-api's `HardwareDriver`; docs/writing-plugins.md):
//! a robot controller never trusts its client. Armed by the first arm
//! command, when no arm command has then arrived for `cycles` of the
//! device's command period, the arm brakes to a
//! stop at the device's decelerations and then goes silent: its channels
//! stop, go stale, and the runtime raises `hardware_failure`. It stays so
//! (the real devices need their error cleared): later commands are ignored.
//!
//! The distance the tool travels once its commands stop, from speed `v`, is
//! at most `v·N·T + v²/(2a)`: `N·T` of the last command, then braking at `a`
//! ([`CommandWatchdog::stopping_distance`]).

use nalgebra::Vector6;

/// Where a watched arm is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WatchdogState {
    /// No command has arrived yet: nothing to miss (the arm holds still).
    Waiting,
    /// Commands arrive; the arm follows them.
    Armed,
    /// No command for too long: braking to a stop.
    Braking,
    /// Stopped, and silent.
    Stopped,
}

/// The watchdog of one arm's command link (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandWatchdog {
    period_s: f64,
    cycles: f64,
    linear_deceleration: f64,
    angular_deceleration: f64,
    since_command_s: f64,
    state: WatchdogState,
}

impl CommandWatchdog {
    /// A watchdog that trips after `cycles` command periods of `period_s`
    /// without a command, then brakes the twist at `linear_deceleration`
    /// (m/s²) and `angular_deceleration` (rad/s²).
    pub fn new(period_s: f64, cycles: f64, linear_deceleration: f64, angular_deceleration: f64) -> Self {
        Self {
            period_s,
            cycles,
            linear_deceleration,
            angular_deceleration,
            since_command_s: 0.0,
            state: WatchdogState::Waiting,
        }
    }

    /// An arm command arrived (the first arms the watchdog). `false` once
    /// tripped: the command is ignored.
    pub fn fed(&mut self) -> bool {
        match self.state {
            WatchdogState::Waiting | WatchdogState::Armed => {
                self.state = WatchdogState::Armed;
                self.since_command_s = 0.0;
                true
            }
            WatchdogState::Braking | WatchdogState::Stopped => false,
        }
    }

    /// Advances by `dt`: trips once the last command is older than
    /// `cycles × period`; while tripped, brakes `twist` (linear, angular)
    /// towards zero. The state after the step.
    pub fn advance(&mut self, dt: f64, twist: &mut Vector6<f64>) -> WatchdogState {
        if self.state == WatchdogState::Waiting {
            return self.state;
        }
        self.since_command_s += dt;
        if self.state == WatchdogState::Armed && self.since_command_s > self.timeout_s() + 1e-9 {
            self.state = WatchdogState::Braking;
        }
        if self.state == WatchdogState::Braking {
            let linear = brake(twist.fixed_rows::<3>(0).norm(), self.linear_deceleration * dt);
            let angular = brake(twist.fixed_rows::<3>(3).norm(), self.angular_deceleration * dt);
            twist.fixed_rows_mut::<3>(0).scale_mut(linear);
            twist.fixed_rows_mut::<3>(3).scale_mut(angular);
            if twist.iter().all(|v| *v == 0.0) {
                self.state = WatchdogState::Stopped;
            }
        }
        self.state
    }

    /// Where the arm is.
    pub fn state(&self) -> WatchdogState {
        self.state
    }

    /// Whether the arm's channels are silent (stopped after a trip).
    pub fn silent(&self) -> bool {
        self.state == WatchdogState::Stopped
    }

    /// How long without a command trips it, s.
    pub fn timeout_s(&self) -> f64 {
        self.cycles * self.period_s
    }

    /// The farthest the tool goes from linear speed `v` once its commands
    /// stop: `v·N·T + v²/(2a)`, m.
    pub fn stopping_distance(&self, v: f64) -> f64 {
        v * self.timeout_s() + v * v / (2.0 * self.linear_deceleration)
    }
}

/// The factor that takes a speed `n` down by `step` (to zero at most).
fn brake(n: f64, step: f64) -> f64 {
    if n <= step { 0.0 } else { (n - step) / n }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_keep_it_armed_and_their_absence_trips_it_after_n_periods() {
        let mut w = CommandWatchdog::new(0.002, 3.0, 5.0, 10.0);
        let mut twist = Vector6::new(0.2, 0.0, 0.0, 0.0, 0.0, 0.5);
        // Before the first command there is nothing to miss.
        for _ in 0..100 {
            assert_eq!(w.advance(0.001, &mut twist), WatchdogState::Waiting);
        }
        for _ in 0..1000 {
            assert!(w.fed());
            assert_eq!(w.advance(0.001, &mut twist), WatchdogState::Armed);
        }
        // No command since the last one (one tick ago): armed while the
        // last command is at most 6 ms old, braking once it is older.
        let mut ticks = 1;
        while w.advance(0.001, &mut twist) == WatchdogState::Armed {
            ticks += 1;
        }
        assert_eq!(ticks + 1, 7, "tripped {} ms after the last command", ticks + 1);
        assert!(!w.fed(), "a tripped watchdog ignores commands");
    }

    #[test]
    fn braking_stops_the_tool_within_the_stopping_distance() {
        let (dt, v) = (0.001, 0.25);
        let mut w = CommandWatchdog::new(0.0071, 3.0, 5.0, 10.0);
        let mut twist = Vector6::new(v, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert!(w.fed());
        let mut travelled = 0.0;
        while w.advance(dt, &mut twist) != WatchdogState::Stopped {
            travelled += twist[0] * dt;
        }
        let bound = w.stopping_distance(v);
        assert!(travelled <= bound && travelled > 0.9 * v * w.timeout_s(), "{travelled} m, bound {bound} m");
        assert!(w.silent() && twist.iter().all(|x| *x == 0.0));
    }
}
