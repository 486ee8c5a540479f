use eima_plugin_api::{AttrValue, AttributeSet, ChannelSlot, Command, ErrorKind, SensorFrame, StepStatus, TickContext};
use eima_runtime::{BuildError, BundleRequest, BundleSource, Registry, SearchPath};

use crate::support::*;

fn load(names: &[&str]) -> Registry {
    let requests: Vec<BundleRequest> =
        names.iter().map(|n| BundleRequest { source: BundleSource::Path(bundle_file(n)), sha256: None }).collect();
    Registry::load(&requests, &SearchPath::with(None, &deps_dir(), None)).unwrap()
}

/// abi_stable caches one library per root-module type in its `load_from_*`
/// helpers; the runtime loads each bundle through its own header, so several
/// bundles of the one root-module type live side by side.
#[test]
fn several_bundles_load_in_one_process() {
    let r = load(&["eima_common", "eima_fixture_misbehaving"]);
    assert_eq!(r.bundles().len(), 2);
    let (common, _) = r.component("common.timeout").unwrap();
    let (fixture, _) = r.component("fixture.panic_in_step").unwrap();
    assert_eq!(common.name, "eima_common");
    assert_eq!(fixture.name, "eima_fixture_misbehaving");
    // Both really answer: build one component of each.
    let seconds = AttributeSet::new().with("seconds", AttrValue::Number(1.0));
    r.build_condition("common.timeout", &seconds, &[]).unwrap();
    r.build_controller("fixture.nan_twist", &AttributeSet::new(), &[]).unwrap();
}

/// A panic in a plugin's constructor comes back as an error naming the
/// component and the panic; the process goes on.
#[test]
fn a_constructor_panic_is_an_error_naming_the_component() {
    let r = load(&["eima_fixture_misbehaving"]);
    let Err(err) = r.build_controller("fixture.panic_in_build", &AttributeSet::new(), &[]) else {
        panic!("built a controller that panics in build");
    };
    let BuildError::Plugin { id, error, .. } = &err else { panic!("{err}") };
    assert_eq!(id, "fixture.panic_in_build");
    assert_eq!(error.kind, ErrorKind::Panicked);
    let text = err.to_string();
    assert!(text.contains("fixture.panic_in_build") && text.contains("deliberate panic in build"), "{text}");
    // Still alive, and the bundle still works.
    r.build_controller("fixture.nan_twist", &AttributeSet::new(), &[]).unwrap();
}

#[test]
fn a_constructor_error_is_reported_as_the_plugin_said() {
    let r = load(&["eima_fixture_misbehaving"]);
    let Err(err) = r.build_controller("fixture.error_in_build", &AttributeSet::new(), &[]) else { panic!() };
    let BuildError::Plugin { error, .. } = &err else { panic!("{err}") };
    assert_eq!(error.kind, ErrorKind::Failed);
    assert!(err.to_string().contains("the device is not connected"), "{err}");
}

/// A panic in `step` becomes a fault naming the component and the call;
/// every later call is refused instead of running on torn state.
#[test]
fn a_step_panic_is_a_fault_and_poisons_the_component() {
    let r = load(&["eima_fixture_misbehaving"]);
    // `after` is an integer attribute; a whole number is one.
    let attrs = AttributeSet::new().with("after", AttrValue::Number(3.0));
    let mut c = r.build_controller("fixture.panic_in_step", &attrs, &[]).unwrap();
    let frame = SensorFrame::new(&[], &[]);
    let ctx = TickContext::default();
    let mut out = Command::None;
    c.enter(&ctx).unwrap();
    for _ in 0..3 {
        assert_eq!(c.step(&frame, &ctx, &mut out).unwrap(), StepStatus::Running);
    }
    let fault = c.step(&frame, &ctx, &mut out).unwrap_err();
    assert_eq!(fault.component, "fixture.panic_in_step");
    assert_eq!(fault.during, "step");
    assert_eq!(fault.error.kind, ErrorKind::Panicked);
    assert!(fault.to_string().contains("deliberate panic in step 3"), "{fault}");
    let again = c.step(&frame, &ctx, &mut out).unwrap_err();
    assert_eq!(again.error.kind, ErrorKind::Poisoned);
}

#[test]
fn a_condition_panic_in_check_is_contained() {
    let r = load(&["eima_fixture_misbehaving"]);
    let mut c = r.build_condition("fixture.panic_in_check", &AttributeSet::new(), &[]).unwrap();
    let fault = c.check(&SensorFrame::new(&[], &[]), &TickContext::default()).unwrap_err();
    assert_eq!(fault.component, "fixture.panic_in_check");
    assert_eq!(fault.error.kind, ErrorKind::Panicked);
    assert!(fault.error.message.contains("index out of bounds"), "{fault}");
}

/// Attributes are checked against the component's schema before its
/// constructor runs: every problem at once, each naming the attribute.
#[test]
fn attributes_are_checked_against_the_schema_before_build() {
    let r = load(&["eima_common"]);
    let bad = AttributeSet::new()
        .with("max_linear_speed", AttrValue::Number(9.0))
        .with("gain", AttrValue::Number(f64::NAN))
        .with("positions", AttrValue::Vector(vec![0.1, 0.2].into()))
        .with("speed", AttrValue::Number(0.1));
    let slot = [ChannelSlot { index: 0, offset: 0, len: 7 }];
    let Err(err) = r.build_controller("common.cartesian_move_to_pose", &bad, &slot) else { panic!() };
    let BuildError::Attributes { problems, .. } = &err else { panic!("{err}") };
    assert_eq!(problems.len(), 4, "{problems:?}");
    let text = err.to_string();
    for needle in [
        "max_linear_speed` = 9 m/s is outside",
        "`gain` must be finite",
        "a multiple of 3",
        "unknown attribute `speed`",
    ] {
        assert!(text.contains(needle), "{needle:?} not in {text}");
    }
    let missing = r.build_condition("common.timeout", &AttributeSet::new(), &[]).err().unwrap();
    assert!(missing.to_string().contains("missing required attribute `seconds`"), "{missing}");
}

#[test]
fn an_unknown_component_gets_a_suggestion() {
    let r = load(&["eima_common"]);
    let err = r.build_condition("common.timeot", &AttributeSet::new(), &[]).err().unwrap();
    assert!(err.to_string().contains("did you mean `common.timeout`?"), "{err}");
    let err = r.build_controller("common.timeout", &AttributeSet::new(), &[]).err().unwrap();
    assert!(err.to_string().contains("is a condition, not a controller"), "{err}");
}

/// The common Cartesian controller, called through the dlopen'ed bundle,
/// drives a simple integrated arm to its waypoint.
#[test]
fn the_common_move_controller_reaches_its_target_through_the_bundle() {
    let r = load(&["eima_common"]);
    let target = [0.45, -0.05, 0.25];
    let attrs = AttributeSet::new()
        .with("positions", AttrValue::Vector(target.to_vec().into()))
        .with("max_linear_speed", AttrValue::Number(0.25));
    let slot = [ChannelSlot { index: 0, offset: 0, len: 7 }];
    let mut c = r.build_controller("common.cartesian_move_to_pose", &attrs, &slot).unwrap();
    let mut pose = [0.30, 0.10, 0.40, 0.0, 0.0, 0.0, 1.0];
    let dt = 0.001;
    let mut done_at = None;
    c.enter(&TickContext::default()).unwrap();
    for tick in 0..10_000u64 {
        let ctx = TickContext { tick, dt_s: dt, time_s: tick as f64 * dt, ..Default::default() };
        let mut out = Command::None;
        let stamps = [ctx.time_s];
        let status = c.step(&SensorFrame::new(&pose, &stamps), &ctx, &mut out).unwrap();
        if status == StepStatus::Done {
            done_at = Some(tick);
            break;
        }
        let v = out.twist().expect("an arm command is a twist").linear;
        let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        assert!(speed <= 0.25 + 1e-9, "speed {speed}");
        for (p, v) in pose.iter_mut().zip(v) {
            *p += v * dt;
        }
    }
    let done_at = done_at.expect("never reached the target");
    let err: f64 = (0..3).map(|i| (pose[i] - target[i]).powi(2)).sum::<f64>().sqrt();
    assert!(err <= 1e-3, "{err}");
    // 0.255 m at ≤ 0.25 m/s takes more than a second.
    assert!(done_at > 1000, "{done_at}");
}
