//! One primitive-controller `step` called three ways, in one run:
//!
//! - `static`: `CartesianMoveToPose::step` called directly, the controller
//!   linked into this benchmark as an rlib (the baseline);
//! - `abi_shim`: the same controller behind its abi_stable trait object and
//!   panic-containment shim, in-process;
//! - `dlopen`: the same controller built by the `eima_common` cdylib, loaded
//!   through the runtime's registry exactly as `eima` loads it, and stepped
//!   through the runtime's contained `Controller` handle.
//!
//! Run with `cargo bench -p eima-runtime --bench plugin_call`. After
//! Criterion's own report it prints the medians and the ratio dlopen/static
//! (target ≤ 1.10).
//!
//! For a figure that does not move with the machine's load, count
//! instructions instead (run from the workspace root):
//!
//! ```text
//! B=$(ls -t target/release/deps/plugin_call-* | grep -v '\.d$' | head -1)
//! for v in static dlopen; do for n in 0 100000; do
//!   PLUGIN_CALL_VARIANT=$v PLUGIN_CALL_COUNT=$n valgrind --tool=callgrind --callgrind-out-file=/dev/null $B 2>&1 | grep refs
//! done; done
//! ```
//!
//! (instructions per call = (refs at 100000 − refs at 0) / 100000).
//!
//! The three loops have one shape: the sensor frame is built once, outside
//! the measured closure. Building it inside made the *static* loop alone
//! twice as slow (70 ns against 37 ns) on this machine, an artefact of how
//! LLVM laid out that one inlined loop, not a cost of either call.

use std::{hint::black_box, path::PathBuf, time::Duration};

use criterion::Criterion;
use eima_common::CartesianMoveToPose;
use eima_plugin_api::{
    AttrValue, AttributeSet, Attributes, ChannelSlot, Command, Component, Inputs, PrimitiveController, SensorFrame,
    TickContext, controller_box,
};
use eima_runtime::{BundleRequest, BundleSource, Registry, SearchPath};

const SLOT: [ChannelSlot; 1] = [ChannelSlot { index: 0, offset: 0, len: 7 }];
/// A pose 0.2 m and 30° away from the target: every step computes a full
/// speed-limited twist (the controller's normal, running path).
const POSE: [f64; 7] = [0.30, 0.10, 0.40, 0.0, 0.0, 0.258_819_045_102_520_7, 0.965_925_826_289_068_3];
const STAMPS: [f64; 1] = [0.0];

fn attributes() -> AttributeSet {
    let given = AttributeSet::new()
        .with("positions", AttrValue::Vector(vec![0.45, -0.05, 0.25].into()))
        .with("orientations", AttrValue::Vector(vec![0.0, 0.0, 0.0, 1.0].into()));
    AttributeSet::resolve(&<CartesianMoveToPose as Component>::Attributes::schema(), &given).expect("valid attributes")
}

fn ctx() -> TickContext {
    TickContext {
        tick: 1,
        time_s: 0.001,
        dt_s: 0.001,
        state_time_s: 0.001,
        controllers_done: false,
        hardware_fault: false,
    }
}

/// The static call, kept out of line as a call into a plugin is, so both
/// measure one call of the controller rather than how far LLVM inlines it
/// into the benchmark loop.
#[inline(never)]
fn static_step(c: &mut CartesianMoveToPose, frame: &SensorFrame<'_>, ctx: &TickContext, out: &mut Command) -> bool {
    c.step(frame, ctx, out).is_ok()
}

fn target_dir() -> PathBuf {
    // target/<profile>/deps/plugin_call-<hash>
    let exe = std::env::current_exe().expect("current exe");
    exe.parent().and_then(|d| d.parent()).and_then(|d| d.parent()).expect("target dir").to_path_buf()
}

fn main() {
    let attrs = attributes();
    let ctx = ctx();

    let build = || {
        let typed = Attributes::from_set(&attrs).expect("typed attributes");
        CartesianMoveToPose::build(typed, &Inputs::new(CartesianMoveToPose::ID, CartesianMoveToPose::READS, &SLOT))
            .expect("build")
    };
    let mut plain = build();
    let mut shimmed = controller_box(build());

    let deps = std::env::current_exe().expect("exe").parent().expect("deps").to_path_buf();
    let bundle = deps.join(SearchPath::file_name("eima_common"));
    let request = BundleRequest { source: BundleSource::Path(bundle), sha256: None };
    let registry = Registry::load(&[request], &SearchPath::with(None, &deps, None)).expect("load eima_common");
    let mut loaded =
        registry.build_controller("common.cartesian_move_to_pose", &attrs, &SLOT).expect("build through the bundle");

    // `PLUGIN_CALL_COUNT=N PLUGIN_CALL_VARIANT=static|abi_shim|dlopen`: run the
    // variant N times and exit, for counting instructions with
    // `valgrind --tool=callgrind` (repeatable, unlike wall time on a VM).
    if let (Ok(n), Ok(variant)) = (std::env::var("PLUGIN_CALL_COUNT"), std::env::var("PLUGIN_CALL_VARIANT")) {
        let n: u64 = n.parse().expect("PLUGIN_CALL_COUNT is a number");
        let frame = SensorFrame::new(&POSE, &STAMPS);
        let mut out = Command::None;
        for _ in 0..n {
            let ok = match variant.as_str() {
                "static" => static_step(&mut plain, black_box(&frame), black_box(&ctx), &mut out),
                "abi_shim" => shimmed.step(black_box(&frame), black_box(&ctx), &mut out).is_ok(),
                "dlopen" => loaded.step(black_box(&frame), black_box(&ctx), &mut out).is_ok(),
                other => panic!("unknown variant {other}"),
            };
            black_box(ok);
        }
        return;
    }

    let out_dir = target_dir().join("criterion");
    let mut c = Criterion::default()
        .output_directory(&out_dir)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .sample_size(60)
        .configure_from_args();

    let mut group = c.benchmark_group("controller_step");
    group.bench_function("static", |b| {
        let mut out = Command::None;
        let frame = SensorFrame::new(&POSE, &STAMPS);
        b.iter(|| black_box(static_step(&mut plain, black_box(&frame), black_box(&ctx), &mut out)))
    });
    group.bench_function("abi_shim", |b| {
        let mut out = Command::None;
        let frame = SensorFrame::new(&POSE, &STAMPS);
        b.iter(|| black_box(shimmed.step(black_box(&frame), black_box(&ctx), &mut out).is_ok()))
    });
    group.bench_function("dlopen", |b| {
        let mut out = Command::None;
        let frame = SensorFrame::new(&POSE, &STAMPS);
        b.iter(|| black_box(loaded.step(black_box(&frame), black_box(&ctx), &mut out).is_ok()))
    });
    group.finish();
    c.final_summary();

    let median = |name: &str| -> Option<f64> {
        let p = out_dir.join("controller_step").join(name).join("new/estimates.json");
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()?;
        v["median"]["point_estimate"].as_f64()
    };
    if let (Some(s), Some(a), Some(d)) = (median("static"), median("abi_shim"), median("dlopen")) {
        println!("\nplugin_call summary (medians of this run):");
        println!("  static    {s:8.2} ns");
        println!("  abi_shim  {a:8.2} ns   ratio to static {:.3}", a / s);
        println!("  dlopen    {d:8.2} ns   ratio to static {:.3}   (target ≤ 1.10)", d / s);
    }
}
