//! The latest-value channel between the control thread and a driver thread
//! (`exec::latest`) against the `triple_buffer` crate, the same workloads
//! measured alternately in one process, so both see the same machine:
//!
//! - publish + read of a 7-value pose sample, in one thread (the
//!   operations' own cost);
//! - a 64-value block copied in, published, read and copied out, in one
//!   thread (a driver's sensor block as `exec::threads` moves it);
//! - publish → read across two threads: how long after publication the
//!   reader sees a sample (the writer publishing every 50 µs).
//!
//! Run with `cargo bench -p eima-runtime --bench latest_channel`. With
//! `-- --callgrind ours|triple_buffer` it only runs the one-thread loops
//! (1,000,000 times each) of that channel, for an instruction count:
//!
//! ```text
//! valgrind --tool=callgrind --toggle-collect='*round_trips*' --callgrind-out-file=/tmp/cg.%p \
//!     target/release/deps/latest_channel-* --callgrind ours
//! ```

use std::{
    hint::black_box,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant},
};

use eima_runtime::exec::latest;

/// A latest-value channel of `f64` blocks, as the runtime uses one.
trait Channel: Sized {
    const NAME: &'static str;
    type Writer: Send + 'static;
    type Reader: Send + 'static;
    fn channel(len: usize) -> (Self::Writer, Self::Reader);
    fn buffer(w: &mut Self::Writer) -> &mut [f64];
    fn publish(w: &mut Self::Writer);
    fn latest(r: &mut Self::Reader) -> (&[f64], bool);
}

/// The runtime's own channel.
struct Ours;

impl Channel for Ours {
    const NAME: &'static str = "ours";
    type Writer = latest::Writer;
    type Reader = latest::Reader;
    fn channel(len: usize) -> (Self::Writer, Self::Reader) {
        latest::channel(len)
    }
    #[inline]
    fn buffer(w: &mut Self::Writer) -> &mut [f64] {
        w.buffer()
    }
    #[inline]
    fn publish(w: &mut Self::Writer) {
        w.publish();
    }
    #[inline]
    fn latest(r: &mut Self::Reader) -> (&[f64], bool) {
        r.latest()
    }
}

/// `triple_buffer`'s, on the same boxed blocks.
struct Triple;

impl Channel for Triple {
    const NAME: &'static str = "triple_buffer";
    type Writer = triple_buffer::Input<Box<[f64]>>;
    type Reader = triple_buffer::Output<Box<[f64]>>;
    fn channel(len: usize) -> (Self::Writer, Self::Reader) {
        triple_buffer::triple_buffer(&vec![f64::NAN; len].into_boxed_slice())
    }
    #[inline]
    fn buffer(w: &mut Self::Writer) -> &mut [f64] {
        w.input_buffer_mut()
    }
    #[inline]
    fn publish(w: &mut Self::Writer) {
        w.publish();
    }
    #[inline]
    fn latest(r: &mut Self::Reader) -> (&[f64], bool) {
        let fresh = r.update();
        (r.output_buffer(), fresh)
    }
}

/// `n` publishes of a 7-value sample, each read back.
#[inline(never)]
fn pose_round_trips<C: Channel>(w: &mut C::Writer, r: &mut C::Reader, n: u32) {
    for i in 0..n {
        C::buffer(w)[0] = f64::from(i);
        C::publish(w);
        black_box(C::latest(r).0[0]);
    }
}

/// `n` blocks of 64 values copied in, published, read and copied out.
#[inline(never)]
fn block_round_trips<C: Channel>(w: &mut C::Writer, r: &mut C::Reader, n: u32, frame: &mut [f64; 64]) {
    for i in 0..n {
        frame[0] = f64::from(i);
        C::buffer(w).copy_from_slice(black_box(&frame[..]));
        C::publish(w);
        let (block, _) = C::latest(r);
        frame.copy_from_slice(block);
        black_box(&frame);
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// ns per publish + read of a pose, and per block round trip.
fn one_thread<C: Channel>() -> (f64, f64) {
    const N: u32 = 2_000_000;
    let (mut w, mut r) = C::channel(7);
    let t0 = Instant::now();
    pose_round_trips::<C>(&mut w, &mut r, N);
    let pose = t0.elapsed().as_secs_f64() / f64::from(N) * 1e9;
    let (mut w, mut r) = C::channel(64);
    let mut frame = [0.0; 64];
    let t0 = Instant::now();
    block_round_trips::<C>(&mut w, &mut r, N, &mut frame);
    let block = t0.elapsed().as_secs_f64() / f64::from(N) * 1e9;
    (pose, block)
}

/// The median and p99 delay, ns, from a publication to the reader seeing it.
fn across_threads<C: Channel>(samples: usize) -> (f64, f64) {
    let (mut w, mut r) = C::channel(7);
    let epoch = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let writer = std::thread::spawn(move || {
        while !s.load(Ordering::Relaxed) {
            C::buffer(&mut w)[0] = epoch.elapsed().as_nanos() as f64;
            C::publish(&mut w);
            let until = Instant::now() + Duration::from_micros(50);
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        }
    });
    let mut delays = Vec::with_capacity(samples);
    while delays.len() < samples {
        let (v, fresh) = C::latest(&mut r);
        if fresh {
            delays.push(epoch.elapsed().as_nanos() as f64 - v[0]);
        }
    }
    stop.store(true, Ordering::Relaxed);
    writer.join().expect("writer");
    delays.sort_by(f64::total_cmp);
    (delays[delays.len() / 2], delays[delays.len() * 99 / 100])
}

fn callgrind<C: Channel>() {
    let (mut w, mut r) = C::channel(7);
    pose_round_trips::<C>(&mut w, &mut r, 1_000_000);
    let (mut w, mut r) = C::channel(64);
    block_round_trips::<C>(&mut w, &mut r, 1_000_000, &mut [0.0; 64]);
    println!("{}: 1,000,000 pose and 1,000,000 block round trips", C::NAME);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--list") {
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--callgrind") {
        match args.get(i + 1).map(String::as_str) {
            Some("ours") => callgrind::<Ours>(),
            Some("triple_buffer") => callgrind::<Triple>(),
            _ => eprintln!("--callgrind ours|triple_buffer"),
        }
        return;
    }
    const ROUNDS: usize = 8;
    let (mut ours, mut triple) = (Vec::new(), Vec::new());
    // Alternate the two (each first in every other round), so that both see
    // the machine as it is.
    let (mut ours_x, mut triple_x) = (Vec::new(), Vec::new());
    for round in 0..ROUNDS {
        if round % 2 == 0 {
            ours.push(one_thread::<Ours>());
            triple.push(one_thread::<Triple>());
            ours_x.push(across_threads::<Ours>(20_000));
            triple_x.push(across_threads::<Triple>(20_000));
        } else {
            triple.push(one_thread::<Triple>());
            ours.push(one_thread::<Ours>());
            triple_x.push(across_threads::<Triple>(20_000));
            ours_x.push(across_threads::<Ours>(20_000));
        }
    }
    let medians = |v: &[(f64, f64)]| {
        let (mut a, mut b): (Vec<f64>, Vec<f64>) = v.iter().copied().unzip();
        (median(&mut a), median(&mut b))
    };
    for (name, one, across) in [("ours", &ours, &ours_x), ("triple_buffer", &triple, &triple_x)] {
        let (pose, block) = medians(one);
        let (delay, p99) = medians(across);
        println!(
            "{name:>13}: pose publish + read {pose:.2} ns, 64-value block round trip {block:.2} ns (one thread); \
             publish → read across threads: median {delay:.0} ns, p99 {p99:.0} ns (medians of {ROUNDS} rounds)"
        );
    }
}
