//! Building a run: every driver, controller and condition of the embodied
//! machine, bound to its channels, actuators and monitor calls.

use std::{collections::HashMap, sync::Arc};

use eima_plugin_api::{ARM, AttrValue, AttributeSet, ChannelSlot, DriverSetup, Pose, channels::ARM_POSE};

use super::{
    Actuator, Channel, DriverCalls, ExecCondition, ExecController, ExecDriver, ExecState, ExecTransition,
    FLANGE_CHANNEL, JOINTS_CHANNEL, Outcome, Prepared, Rig, StartError, budget, control,
    joints::{JointLimits, JointStats},
    monitor::{CallKind, CallTable, Monitor},
    property_names,
};
use crate::{
    action::{Property, StateType},
    manifest::Manifest,
    plugin::{BuildError, Registry},
    translate::{EmbodiedMachine, EmbodiedState},
};

/// What the manifest's drivers give a run.
struct Devices {
    drivers: Vec<ExecDriver>,
    channels: Vec<Channel>,
    actuators: Vec<Actuator>,
    joint_limits: Option<JointLimits>,
    /// Values in the frame.
    values: usize,
}

/// The manifest must name a driver.
fn has_drivers(manifest: &Manifest) -> Result<(), StartError> {
    if manifest.drivers.is_empty() {
        return Err(StartError::Manifest(format!(
            "{}: the manifest names no [[driver]]: nothing would move",
            manifest.file.display()
        )));
    }
    Ok(())
}

/// The manifest must have drivers and limits, the machine a rate.
fn check_runnable(machine: &EmbodiedMachine, manifest: &Manifest) -> Result<f64, StartError> {
    let rate = machine.control_rate_hz;
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(StartError::Inconsistent(format!("control_rate_hz {rate} is not a positive rate")));
    }
    has_drivers(manifest)?;
    // Translation refuses a manifest without limits; an embodied machine
    // run directly (`--embodied`) has not been through it, and the safety
    // filter must never run without them.
    if manifest.limits.is_none() {
        return Err(StartError::Manifest(format!(
            "{}: the manifest has no [limits] (speeds and workspace box): nothing runs without its safety limits; add [limits]",
            manifest.file.display()
        )));
    }
    Ok(1.0 / rate)
}

/// A driver entry's attributes, its `backend` among them if the driver offers a choice.
fn driver_attributes(manifest: &Manifest, registry: &Registry, i: usize) -> Result<AttributeSet, StartError> {
    let entry = &manifest.drivers[i];
    let descriptor = registry.component(&entry.id).map(|(_, d)| d);
    let mut attributes = entry.attributes.clone();
    if let Some(d) = descriptor {
        crate::translate::resolve_files(&d.attributes, &mut attributes, &manifest.dir);
    }
    if let Some(backend) = &entry.backend {
        let offers = descriptor.is_some_and(|d| d.attribute_index("backend").is_some());
        if !offers {
            return Err(StartError::Manifest(format!(
                "{}:{}: driver `{}` offers no choice of backend (it has no `backend` attribute), so `backend = \"{backend}\"` cannot be honoured; remove it, or use a driver that has that backend",
                manifest.file.display(),
                entry.at.line,
                entry.id
            )));
        }
        attributes.set("backend", AttrValue::Text(backend.as_str().into()));
    }
    Ok(attributes)
}

/// Builds the manifest's drivers; lays out their channels in the frame.
/// `driver(i, attributes)` gives driver entry `i` (built, or a session's).
fn devices(
    manifest: &Manifest,
    registry: &Registry,
    calls: &mut CallTable,
    mut driver: impl FnMut(usize, &AttributeSet) -> Result<crate::plugin::Driver, StartError>,
) -> Result<Devices, StartError> {
    let mut out =
        Devices { drivers: Vec::new(), channels: Vec::new(), actuators: Vec::new(), joint_limits: None, values: 0 };
    for (i, entry) in manifest.drivers.iter().enumerate() {
        let attributes = driver_attributes(manifest, registry, i)?;
        let driver = driver(i, &attributes)?;
        let (bundle, d) = registry.component(&entry.id).expect("built, so known");
        if out.joint_limits.is_none()
            && let Some(c) = d.provides.iter().find(|c| c.name == JOINTS_CHANNEL)
        {
            // The values the driver was built with, defaults filled in.
            let resolved = AttributeSet::resolve(&d.attributes, &attributes).unwrap_or_default();
            out.joint_limits = Some(JointLimits::from_attributes(&resolved, c.len as usize, &entry.id));
            // The arm starts at the manifest's home joints: one per joint.
            if let Some(robot) = &manifest.robot
                && robot.home_joints.len() != c.len as usize
            {
                return Err(StartError::Manifest(format!(
                    "{}:{}: `robot.home_joints` has {} values, and the arm of driver `{}` has {} joints: give one value per joint",
                    manifest.file.display(),
                    robot.at.line,
                    robot.home_joints.len(),
                    entry.id,
                    c.len
                )));
            }
        }
        let mut slots = Vec::new();
        for c in d.provides.iter() {
            let slot = ChannelSlot { index: out.channels.len() as u32, offset: out.values as u32, len: c.len };
            out.values += c.len as usize;
            slots.push(slot);
            out.channels.push(Channel {
                name: c.name.to_string(),
                unit: c.unit.to_string(),
                slot,
                period_s: c.period_s,
                driver: i,
                display_only: c.display_only || crate::plugin::DISPLAY_ONLY_CHANNELS.contains(&c.name.as_str()),
            });
        }
        for (k, a) in d.actuators.iter().enumerate() {
            out.actuators.push(Actuator { name: a.to_string(), driver: i, index: k as u32 });
        }
        let mut id = |call| calls.id(&entry.id, &bundle.name, call, CallKind::Driver);
        let calls = DriverCalls {
            start: id("start"),
            command: id("command"),
            publish: id("publish"),
            advance: id("advance"),
            stop: id("stop"),
        };
        out.drivers.push(ExecDriver { driver, slots, calls });
    }
    Ok(out)
}

/// Builds the states' controllers and conditions, bound to their channel
/// slots and monitor calls.
struct StateBuilder<'a> {
    registry: &'a Registry,
    by_name: HashMap<&'a str, ChannelSlot>,
    published: String,
    index: HashMap<&'a str, usize>,
    actuators: &'a [Actuator],
    calls: &'a mut CallTable,
}

impl StateBuilder<'_> {
    fn slots(&self, state: &str, id: &str) -> Result<Vec<ChannelSlot>, StartError> {
        let (_, d) = self.registry.component(id).ok_or_else(|| StartError::Build {
            state: state.to_owned(),
            error: BuildError::UnknownComponent { id: id.to_owned(), suggestion: None },
        })?;
        d.requires
            .iter()
            .map(|ch| {
                self.by_name.get(ch.name.as_str()).copied().ok_or_else(|| StartError::MissingChannel {
                    state: state.to_owned(),
                    component: id.to_owned(),
                    channel: ch.name.to_string(),
                    published: self.published.clone(),
                })
            })
            .collect()
    }

    fn call_ids(&mut self, id: &str, kind: CallKind, calls: [&'static str; 3]) -> [super::CallId; 3] {
        let bundle = self.registry.component(id).map(|(b, _)| b.name.clone()).unwrap_or_default();
        calls.map(|call| self.calls.id(id, &bundle, call, kind))
    }

    fn state(&mut self, s: &EmbodiedState) -> Result<ExecState, StartError> {
        let build = |error| StartError::Build { state: s.name.clone(), error };
        let mut controllers = Vec::new();
        for c in &s.controllers {
            let slots = self.slots(&s.name, &c.id)?;
            let controller = self.registry.build_controller(&c.id, &c.attributes, &slots).map_err(build)?;
            let actuator = self.actuators.iter().position(|a| a.name == c.actuator).ok_or_else(|| {
                StartError::MissingActuator {
                    state: s.name.clone(),
                    component: c.id.clone(),
                    actuator: c.actuator.clone(),
                }
            })?;
            let calls = self.call_ids(&c.id, CallKind::Controller, ["enter", "step", "set_attribute"]);
            controllers.push(ExecController { controller, actuator, priority: c.priority, calls });
        }
        let mut transitions = Vec::new();
        for t in &s.transitions {
            let destination = *self.index.get(t.destination.as_str()).ok_or_else(|| {
                StartError::Inconsistent(format!(
                    "state `{}` has a transition to `{}`, which is no state",
                    s.name, t.destination
                ))
            })?;
            let mut conditions = Vec::new();
            let mut properties: Vec<Property> = Vec::new();
            for c in &t.conditions {
                let slots = self.slots(&s.name, &c.id)?;
                let condition = self.registry.build_condition(&c.id, &c.attributes, &slots).map_err(build)?;
                let calls = self.call_ids(&c.id, CallKind::Condition, ["enter", "check", "set_attribute"]);
                conditions.push(ExecCondition { condition, calls });
                if !properties.contains(&c.property) {
                    properties.push(c.property);
                }
            }
            let hardware_failure = properties.contains(&Property::HardwareFailure);
            transitions.push(ExecTransition { destination, conditions, properties, hardware_failure });
        }
        let end = match s.ty {
            StateType::Success => Some(Outcome::Success),
            StateType::Failure => Some(Outcome::Failure),
            _ => None,
        };
        Ok(ExecState { name: s.name.clone(), end, controllers, transitions })
    }
}

/// The states' components and their schemas, for the control socket.
fn catalog(machine: &EmbodiedMachine, registry: &Registry) -> control::Catalog {
    let schema =
        |id: &str| registry.component(id).map(|(_, d)| d.attributes.iter().cloned().collect()).unwrap_or_default();
    let states = machine
        .states
        .iter()
        .map(|s| {
            let controllers = s.controllers.iter().enumerate().map(|(i, c)| control::CatalogComponent {
                id: c.id.clone(),
                property: None,
                target: control::Target::Controller(i),
                schema: schema(&c.id),
            });
            let conditions = s.transitions.iter().enumerate().flat_map(|(ti, t)| {
                t.conditions.iter().enumerate().map(move |(ci, c)| control::CatalogComponent {
                    id: c.id.clone(),
                    property: Some(c.property.name().to_owned()),
                    target: control::Target::Condition(ti, ci),
                    schema: schema(&c.id),
                })
            });
            (s.name.clone(), controllers.chain(conditions).collect())
        })
        .collect();
    control::Catalog { states }
}

/// What the drivers are told at start: the rate, the robot's base and
/// home, the world (the action's beliefs until a scenario replaces them).
fn driver_setup(machine: &EmbodiedMachine, manifest: &Manifest, dt: f64) -> DriverSetup {
    setup_of(manifest, dt, crate::scenario::world_from_beliefs(&machine.world))
}

/// What the drivers are told at start, in `world`.
pub(super) fn setup_of(manifest: &Manifest, dt: f64, world: crate::scenario::WorldSpec) -> DriverSetup {
    let robot = manifest.robot.as_ref();
    DriverSetup {
        control_dt_s: dt,
        base_pose: Pose {
            position: robot.map_or([0.0; 3], |r| r.base_position),
            orientation: robot.map_or([0.0, 0.0, 0.0, 1.0], |r| r.base_orientation),
        },
        home_joints: robot.map(|r| r.home_joints.iter().copied().collect()).unwrap_or_default(),
        world,
    }
}

/// The manifest's drivers, built, and the size of the frame they fill.
pub(super) struct BuiltDrivers {
    pub drivers: Vec<ExecDriver>,
    /// Values in the frame.
    pub values: usize,
    /// Channels in the frame.
    pub channels: usize,
}

/// Builds the manifest's drivers (for a [`Rig`]).
pub(super) fn devices_only(manifest: &Manifest, registry: &Registry) -> Result<BuiltDrivers, StartError> {
    has_drivers(manifest)?;
    let d = devices(manifest, registry, &mut CallTable::default(), |i, a| build_driver(manifest, registry, i, a))?;
    Ok(BuiltDrivers { drivers: d.drivers, values: d.values, channels: d.channels.len() })
}

/// What the tick checks of channel `c` at a control period of `dt`.
fn watched(c: &Channel, dt: f64) -> super::Watched {
    super::Watched {
        index: c.slot.index,
        offset: c.slot.offset,
        len: c.slot.len,
        driver: c.driver as u32,
        stale_after: 3.0 * c.period_s.max(dt) + 1e-9,
        display_only: c.display_only,
    }
}

/// Builds driver entry `i` of the manifest.
fn build_driver(
    manifest: &Manifest,
    registry: &Registry,
    i: usize,
    attributes: &AttributeSet,
) -> Result<crate::plugin::Driver, StartError> {
    registry
        .build_driver(&manifest.drivers[i].id, attributes)
        .map_err(|error| StartError::Build { state: "drivers".to_owned(), error })
}

/// Builds everything a run of `machine` needs from the manifest's drivers
/// and the loaded bundles.
pub fn prepare(machine: &EmbodiedMachine, manifest: &Manifest, registry: &Registry) -> Result<Prepared, StartError> {
    let dt = check_runnable(machine, manifest)?;
    let mut calls = CallTable::default();
    let devices = devices(manifest, registry, &mut calls, |i, a| build_driver(manifest, registry, i, a))?;
    assemble(machine, manifest, registry, dt, calls, devices).map_err(|b| b.0)
}

/// Why a run on a session's drivers could not be built, and the drivers back.
pub struct NotPrepared {
    /// Why.
    pub error: StartError,
    /// The session's drivers, untouched.
    pub rig: Rig,
}

/// Builds a run of `machine` on a session's drivers, started and kept
/// running (`eima serve`): they are not started again, and at the run's end
/// they are parked, not stopped ([`Prepared::run_on_rig`]). On an error the
/// rig is handed back untouched.
pub fn prepare_on(
    machine: &EmbodiedMachine,
    manifest: &Manifest,
    registry: &Registry,
    rig: Rig,
) -> Result<Prepared, Box<NotPrepared>> {
    let dt = match check_runnable(machine, manifest) {
        Ok(dt) if (dt - rig.dt).abs() <= 1e-12 => dt,
        Ok(dt) => {
            let e = format!("the machine runs at {} Hz, the session's drivers at {} Hz", 1.0 / dt, 1.0 / rig.dt);
            return Err(Box::new(NotPrepared { error: StartError::Inconsistent(e), rig }));
        }
        Err(error) => return Err(Box::new(NotPrepared { error, rig })),
    };
    let Rig { drivers, data, stamps, time_s, driver_times, world, dt: rig_dt } = rig;
    let mut kept: Vec<Option<crate::plugin::Driver>> = drivers.into_iter().map(|d| Some(d.driver)).collect();
    let mut calls = CallTable::default();
    let built = devices(manifest, registry, &mut calls, |i, _| {
        kept.get_mut(i).and_then(Option::take).ok_or_else(|| StartError::Manifest("the session lost a driver".into()))
    });
    let devices = match built {
        Ok(d) if d.values == data.len() && d.channels.len() == stamps.len() => d,
        // (the same manifest gives the same layout: this is a defect's guard)
        other => {
            let e = other.err().unwrap_or_else(|| StartError::Manifest("the session's frame has changed".into()));
            // Whatever was taken is in `other` (dropped with it): a defect, never a user's input.
            let drivers = kept.into_iter().flatten().map(|driver| ExecDriver {
                driver,
                slots: Vec::new(),
                calls: DriverCalls::default(),
            });
            let rig = Rig { drivers: drivers.collect(), data, stamps, time_s, driver_times, world, dt: rig_dt };
            return Err(Box::new(NotPrepared { error: e, rig }));
        }
    };
    let mut prepared = match assemble(machine, manifest, registry, dt, calls, devices) {
        Ok(p) => p,
        Err(b) => {
            let (error, drivers) = *b;
            return Err(Box::new(NotPrepared {
                error,
                rig: Rig { drivers, data, stamps, time_s, driver_times, world, dt: rig_dt },
            }));
        }
    };
    prepared.data = data;
    prepared.stamps = stamps;
    prepared.setup.world = world;
    prepared.session = Some(super::Session { driver_times, time0_s: time_s });
    Ok(prepared)
}
/// The run of `machine` on `devices`; on an error, the devices' drivers back.
fn assemble(
    machine: &EmbodiedMachine,
    manifest: &Manifest,
    registry: &Registry,
    dt: f64,
    mut calls: CallTable,
    devices: Devices,
) -> Result<Prepared, Box<(StartError, Vec<ExecDriver>)>> {
    let Devices { drivers, channels, actuators, joint_limits, values } = devices;
    let by_name: HashMap<&str, ChannelSlot> = channels.iter().map(|c| (c.name.as_str(), c.slot)).collect();
    let mut builder = StateBuilder {
        registry,
        published: channels.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        by_name: by_name.clone(),
        index: machine.states.iter().enumerate().map(|(i, s)| (s.name.as_str(), i)).collect(),
        actuators: &actuators,
        calls: &mut calls,
    };
    let states = match machine.states.iter().map(|s| builder.state(s)).collect::<Result<Vec<_>, _>>() {
        Ok(states) => states,
        Err(e) => return Err(Box::new((e, drivers))),
    };
    let Some(&initial) = builder.index.get(machine.initial.as_str()) else {
        let e = StartError::Inconsistent(format!("the initial state `{}` is no state", machine.initial));
        return Err(Box::new((e, drivers)));
    };

    let setup = driver_setup(machine, manifest, dt);
    let joints = by_name
        .get(JOINTS_CHANNEL)
        .map(|&slot| JointStats::new(slot, by_name.get(FLANGE_CHANNEL).copied(), joint_limits.unwrap_or_default()));
    let bundle_of = registry
        .bundles()
        .iter()
        .flat_map(|b| b.components.iter().map(|c| (c.id.to_string(), b.name.clone())))
        .collect();
    let n = channels.len();
    let watched = channels.iter().map(|c| watched(c, dt)).collect();
    let stall = by_name.get(ARM_POSE.name).map(|&slot| super::stall::StallWatch::new(slot));
    let names = super::Names {
        states: states.iter().map(|s| s.name.clone()).collect(),
        vias: states.iter().map(|s| s.transitions.iter().map(|t| property_names(&t.properties)).collect()).collect(),
    };
    Ok(Prepared {
        platform: machine.platform.clone(),
        action: machine.action.clone(),
        dt,
        initial,
        states,
        monitor: Arc::new(Monitor::new(drivers.len())),
        drivers,
        arm: actuators.iter().position(|a| a.name == ARM),
        pose_slot: by_name.get(ARM_POSE.name).copied(),
        actuators,
        stamps: vec![f64::NAN; n],
        watched,
        checked_stamps: vec![f64::NAN; n],
        driver_ids: manifest.drivers.iter().map(|d| d.id.clone()).collect(),
        channels,
        data: vec![0.0; values],
        limits: manifest.limits.clone(),
        setup,
        joints,
        stall,
        scenario: None,
        counters: registry.bundles().iter().filter_map(|b| b.allocations.map(|f| (b.name.clone(), f))).collect(),
        catalog: Some(catalog(machine, registry)),
        control: None,
        recording: None,
        log_poses: false,
        poses: None,
        budgets: budget::Budgets::from_manifest(manifest.budgets.as_ref()),
        manifest_budgets: manifest.budgets.clone(),
        calls: Arc::new(calls),
        bundle_of,
        names: Arc::new(names),
        status: None,
        session: None,
        parked: None,
    })
}
