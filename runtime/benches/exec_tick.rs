//! Executor figures, measured in one run:
//!
//! - the cost of a lockstep tick of a real action (pick_and_place on the
//!   test platform: its controllers, conditions and the kinematic fixture
//!   sim — light physics), as loop time / ticks over repeated runs;
//! - a sensor channel's publish → read (the triple buffer, one 7-value pose
//!   sample), in one thread (the operations' cost) and across two threads
//!   (the time until a published sample is seen).
//!
//! Run with `cargo bench -p eima-runtime --bench exec_tick`.

use std::{
    hint::black_box,
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    time::Instant,
};

use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::{ActionOptions, check_file},
    exec::{RunOptions, latest, prepare},
    translate::translate,
};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo").to_path_buf();
    let manifest = Manifest::from_path(&repo.join("tests/fixtures/manifests/test_platform.toml")).expect("manifest");
    let exe = std::env::current_exe().expect("exe");
    let search = SearchPath::with(None, &manifest.dir, Some(exe.clone()));
    let registry = Registry::load(&manifest.bundles, &search).expect("bundles");
    let checked = check_file(&repo.join("actions/pick_and_place.xml"), &ActionOptions::default()).expect("action");
    let machine =
        translate(checked.machine.as_ref().expect("valid"), &checked.source, &manifest, &registry).expect("translates");

    // Lockstep tick cost.
    let mut per_tick = Vec::new();
    let mut ticks = 0;
    for _ in 0..15 {
        let prepared = prepare(&machine, &manifest, &registry).expect("prepare");
        let t0 = Instant::now();
        let report = prepared.run(&RunOptions::default());
        let elapsed = t0.elapsed().as_secs_f64();
        ticks = report.ticks;
        per_tick.push(elapsed / report.ticks as f64 * 1e9);
    }
    let tick_ns = median(&mut per_tick);
    println!("lockstep tick (pick_and_place, {ticks} ticks, 15 runs incl. start-up): median {tick_ns:.0} ns per tick");

    // Channel publish + read, one thread.
    let (mut w, mut r) = latest::channel(7, f64::NAN);
    let n = 2_000_000u32;
    let mut samples = Vec::new();
    for _ in 0..7 {
        let t0 = Instant::now();
        for i in 0..n {
            w.buffer()[0] = f64::from(i);
            w.publish();
            black_box(r.latest().0[0]);
        }
        samples.push(t0.elapsed().as_secs_f64() / f64::from(n) * 1e9);
    }
    let same_thread = median(&mut samples);
    println!("channel publish + read, one thread: median {same_thread:.1} ns");

    // Across threads: the writer publishes its clock; the reader measures
    // how long after publication it sees each new sample.
    let (mut w, mut r) = latest::channel(7, f64::NAN);
    let epoch = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    let published = Arc::new(AtomicU64::new(0));
    let (s, p) = (stop.clone(), published.clone());
    let writer = std::thread::spawn(move || {
        while !s.load(Ordering::Relaxed) {
            let t = epoch.elapsed().as_nanos() as f64;
            w.buffer()[0] = t;
            w.publish();
            p.fetch_add(1, Ordering::Relaxed);
            let until = Instant::now() + std::time::Duration::from_micros(50);
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        }
    });
    let mut latencies = Vec::with_capacity(100_000);
    while latencies.len() < 100_000 {
        let (v, fresh) = r.latest();
        if fresh {
            latencies.push(epoch.elapsed().as_nanos() as f64 - v[0]);
        }
    }
    stop.store(true, Ordering::Relaxed);
    writer.join().expect("writer");
    let p99 = {
        latencies.sort_by(f64::total_cmp);
        latencies[latencies.len() * 99 / 100]
    };
    let cross = median(&mut latencies);
    println!(
        "channel publish → read across threads: median {cross:.0} ns, p99 {p99:.0} ns (writer publishing every 50 µs)"
    );
}
