//! A session's drivers (`eima serve`): built and started once, kept across
//! the runs of many actions, parked (the arm commanded still, the hand left
//! as it was) between them, and stopped only at the session's end.
//!
//! The world they simulate persists from one run to the next: an object
//! stays where the last action left it. The session's clock goes on too: a
//! run starts at the rig's [`time_s`](Rig::time_s), so the drivers' own
//! schedules (each sensor's next sample) and every stamp stay monotonic;
//! reports give times from the run's own start, as `eima run` does.

use super::{ExecDriver, StartError, watchdog::START_DEADLINE};
use crate::{manifest::Manifest, plugin::Registry, scenario::WorldSpec};

/// Drivers built and started once, with the sensor frame they fill.
pub struct Rig {
    pub(super) drivers: Vec<ExecDriver>,
    pub(super) data: Vec<f64>,
    pub(super) stamps: Vec<f64>,
    /// Where the next run's clock starts, s of the session's time.
    pub(super) time_s: f64,
    /// Each driver's time at its next tick, s: its own clock, which is
    /// where its next run goes on (a driver thread the machine did not
    /// schedule for a while skipped ticks, and is behind the control's).
    pub(super) driver_times: Vec<f64>,
    pub(super) world: WorldSpec,
    pub(super) dt: f64,
}

/// What the watchdog of a rig's `start`/`stop` found.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The drivers could not be built or started.
    #[error("{0}")]
    Start(StartError),
    /// A driver's `start` or `stop` did not return in time (its thread is left).
    #[error("driver `{driver}` did not return from `{call}` within {} s", START_DEADLINE.as_secs())]
    Stuck {
        /// The driver.
        driver: String,
        /// `start` or `stop`.
        call: &'static str,
    },
}

impl Rig {
    /// Builds the manifest's drivers and starts them in `world` (each
    /// `start` within the watchdog's start deadline, on a thread of its own).
    ///
    /// Its clock starts at 0: a driver keeps time of its own from its
    /// `start` (the Melfa's sim renders its pads by it), which must agree with
    /// the times the runtime publishes at. A run on the rig goes on from where
    /// the last one's drivers stood, so the two stay together.
    pub fn start(manifest: &Manifest, registry: &Registry, world: WorldSpec) -> Result<Rig, RigError> {
        let time_s = 0.0;
        let dt = 1.0 / manifest.control_rate_hz;
        let prepared = super::prepare::devices_only(manifest, registry).map_err(RigError::Start)?;
        let setup = super::prepare::setup_of(manifest, dt, world.clone());
        let mut drivers = Vec::new();
        for d in prepared.drivers {
            let id = d.driver.id().to_owned();
            let setup = setup.clone();
            let Some((d, started)) = within_deadline(d, "start", move |d| d.driver.start(&setup)) else {
                // The ones started already are stopped (the stuck one is left).
                let (data, stamps, driver_times) = (Vec::new(), Vec::new(), Vec::new());
                let _ = Rig { drivers, data, stamps, time_s, driver_times, world, dt }.stop();
                return Err(RigError::Stuck { driver: id, call: "start" });
            };
            drivers.push(d);
            if let Err(f) = started {
                // The ones started already are stopped again.
                let driver_times = Vec::new();
                let (data, stamps) = (Vec::new(), Vec::new());
                let _ = Rig { drivers, data, stamps, time_s, driver_times, world, dt }.stop();
                return Err(RigError::Start(StartError::DriverStart(f)));
            }
        }
        let driver_times = vec![time_s; drivers.len()];
        Ok(Rig {
            drivers,
            data: vec![0.0; prepared.values],
            stamps: vec![f64::NAN; prepared.channels],
            time_s,
            driver_times,
            world,
            dt,
        })
    }

    /// Stops every driver (the arm was parked at the end of the last run).
    /// The drivers whose `stop` failed or did not return, named.
    pub fn stop(self) -> Result<(), String> {
        let mut failed = Vec::new();
        for d in self.drivers {
            let id = d.driver.id().to_owned();
            match within_deadline(d, "stop", |d| d.driver.stop()) {
                Some((_, Ok(()))) => {}
                Some((_, Err(f))) => failed.push(format!("{id}: {f}")),
                None => failed.push(format!("{id}: did not return from `stop` within {} s", START_DEADLINE.as_secs())),
            }
        }
        if failed.is_empty() { Ok(()) } else { Err(failed.join("; ")) }
    }

    /// The world the drivers were started in.
    pub fn world(&self) -> &WorldSpec {
        &self.world
    }

    /// The session's time, s: where the next run starts.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
}

/// Runs `call` on `driver` on a thread of its own and waits for it at most
/// [`START_DEADLINE`]: the driver back with the call's result, or `None`
/// if it did not return (the driver stays with its stuck thread, and the
/// process must exit).
fn within_deadline<T: Send + 'static>(
    mut driver: ExecDriver,
    name: &'static str,
    call: impl FnOnce(&mut ExecDriver) -> T + Send + 'static,
) -> Option<(ExecDriver, T)> {
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    std::thread::Builder::new()
        .name(format!("eima-driver-{name}"))
        .spawn(move || {
            let result = call(&mut driver);
            let _ = tx.send((driver, result));
        })
        .ok()?;
    rx.recv_timeout(START_DEADLINE).ok()
}
