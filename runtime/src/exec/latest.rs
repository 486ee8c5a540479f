//! A lock-free "latest sample wins" channel for a fixed-size block of
//! numbers between two threads: a triple buffer. The writer fills its own
//! buffer and swaps it into the middle; the reader swaps the middle out when
//! it is fresh. Neither blocks, neither allocates after creation, and the
//! reader always sees one whole sample.

use std::{
    cell::UnsafeCell,
    sync::{
        Arc,
        atomic::{AtomicU8, Ordering},
    },
};

const FRESH: u8 = 4;
const INDEX: u8 = 3;

struct Shared {
    buffers: [UnsafeCell<Box<[f64]>>; 3],
    /// The middle buffer's index, and `FRESH` once the writer has swapped a
    /// new sample in that the reader has not taken.
    middle: AtomicU8,
}

// SAFETY: the three buffers are partitioned between the writer (its index),
// the reader (its index) and the middle (the atomic); each buffer is only
// touched by the one side that holds its index, and indices change hands
// only through the atomic swap (AcqRel), which orders the buffer's contents.
unsafe impl Sync for Shared {}
// SAFETY: as above; the buffers themselves are plain `f64`s.
unsafe impl Send for Shared {}

/// The writing end.
pub struct Writer {
    shared: Arc<Shared>,
    index: u8,
}

/// The reading end.
pub struct Reader {
    shared: Arc<Shared>,
    index: u8,
}

/// A channel of blocks of `len` numbers.
pub fn channel(len: usize) -> (Writer, Reader) {
    let block = || UnsafeCell::new(vec![f64::NAN; len].into_boxed_slice());
    let shared = Arc::new(Shared { buffers: [block(), block(), block()], middle: AtomicU8::new(1) });
    (Writer { shared: shared.clone(), index: 0 }, Reader { shared, index: 2 })
}

impl Writer {
    /// The buffer to fill with the next sample.
    #[inline]
    pub fn buffer(&mut self) -> &mut [f64] {
        // SAFETY: `self.index` is the writer's own buffer (see `Shared`).
        unsafe { &mut *self.shared.buffers[self.index as usize].get() }
    }

    /// Makes the filled buffer the latest sample.
    #[inline]
    pub fn publish(&mut self) {
        let old = self.shared.middle.swap(self.index | FRESH, Ordering::AcqRel);
        self.index = old & INDEX;
    }
}

impl Reader {
    /// The latest sample (the same as last time if none came since), and
    /// whether it is new.
    #[inline]
    pub fn latest(&mut self) -> (&[f64], bool) {
        let fresh = self.shared.middle.load(Ordering::Acquire) & FRESH != 0;
        if fresh {
            let old = self.shared.middle.swap(self.index, Ordering::AcqRel);
            self.index = old & INDEX;
        }
        // SAFETY: `self.index` is the reader's own buffer (see `Shared`).
        (unsafe { &*self.shared.buffers[self.index as usize].get() }, fresh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reader_sees_the_latest_whole_sample() {
        let (mut w, mut r) = channel(3);
        assert!(!r.latest().1);
        w.buffer().copy_from_slice(&[1.0, 1.0, 1.0]);
        w.publish();
        w.buffer().copy_from_slice(&[2.0, 2.0, 2.0]);
        w.publish();
        let (v, fresh) = r.latest();
        assert!(fresh);
        assert_eq!(v, &[2.0, 2.0, 2.0]);
        assert_eq!(r.latest(), (&[2.0, 2.0, 2.0][..], false));
    }

    /// Across threads, every read is one whole sample (all equal numbers),
    /// and samples never go back in time.
    #[test]
    fn no_torn_or_stale_reads_across_threads() {
        let (mut w, mut r) = channel(64);
        let writer = std::thread::spawn(move || {
            for i in 1..=200_000u32 {
                w.buffer().iter_mut().for_each(|x| *x = f64::from(i));
                w.publish();
            }
        });
        let mut last = 0.0;
        while !writer.is_finished() || last < 200_000.0 {
            let (v, _) = r.latest();
            let first = v[0];
            if first.is_nan() {
                continue;
            }
            assert!(v.iter().all(|x| *x == first), "torn read");
            assert!(first >= last, "went back from {last} to {first}");
            last = first;
            if writer.is_finished() && r.latest().0[0] == 200_000.0 {
                break;
            }
        }
        writer.join().unwrap();
    }
}
