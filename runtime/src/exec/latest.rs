//! A lock-free "latest sample wins" channel for a fixed-size block of
//! values between two threads (sensor samples one way, the actuators'
//! commands the other): `triple_buffer`'s triple buffer of boxed blocks.
//! The writer fills its own buffer and swaps it into the middle; the reader
//! swaps the middle out when it is fresh. Neither blocks, neither allocates
//! after creation (the blocks are allocated by `channel`), and the reader
//! always sees one whole sample. Before any sample, the reader sees a block
//! of the `channel`'s `empty` value.

/// The writing end.
pub struct Writer<T: Send = f64>(triple_buffer::Input<Box<[T]>>);

/// The reading end.
pub struct Reader<T: Send = f64>(triple_buffer::Output<Box<[T]>>);

/// A channel of blocks of `len` values, each `empty` before the first sample.
pub fn channel<T: Clone + Send>(len: usize, empty: T) -> (Writer<T>, Reader<T>) {
    let (input, output) = triple_buffer::triple_buffer(&vec![empty; len].into_boxed_slice());
    (Writer(input), Reader(output))
}

impl<T: Send> Writer<T> {
    /// The buffer to fill with the next sample.
    #[inline]
    pub fn buffer(&mut self) -> &mut [T] {
        self.0.input_buffer_mut()
    }

    /// Makes the filled buffer the latest sample.
    #[inline]
    pub fn publish(&mut self) {
        // (It says whether the reader missed the previous sample: latest wins.)
        self.0.publish();
    }
}

impl<T: Send> Reader<T> {
    /// The latest sample (the same as last time if none came since), and
    /// whether it is new.
    #[inline]
    pub fn latest(&mut self) -> (&[T], bool) {
        let fresh = self.0.update();
        (self.0.output_buffer(), fresh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reader_sees_the_latest_whole_sample() {
        let (mut w, mut r) = channel(3, f64::NAN);
        let (first, fresh) = r.latest();
        assert!(!fresh && first.len() == 3 && first.iter().all(|x| x.is_nan()), "{first:?}");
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
        let (mut w, mut r) = channel(64, f64::NAN);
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
