//! A small deterministic random source (SplitMix64), so sensor noise is
//! reproducible from a scenario's seed and needs no dependency.

/// SplitMix64 (Steele, Lea, Flood 2014): fast, 64-bit state, good enough
/// for sensor noise; never for anything secret.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// A source seeded with `seed`; equal seeds give equal sequences.
    pub fn new(seed: u64) -> Self {
        Self { state: seed ^ 0x9E37_79B9_7F4A_7C15, spare: None }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller, both values used).
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let u1 = self.uniform().max(f64::MIN_POSITIVE);
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// Approximately standard normal, cheaply: the sum of four uniforms,
    /// centred and scaled to unit variance (Irwin–Hall; tails end at ±3.46).
    /// What sensor noise needs, at a fraction of [`normal`](Self::normal)'s cost.
    pub fn noise(&mut self) -> f64 {
        // The four uniforms are the four 16-bit quarters of one draw.
        let r = self.next_u64();
        let sum = (r & 0xFFFF) + ((r >> 16) & 0xFFFF) + ((r >> 32) & 0xFFFF) + (r >> 48);
        (sum as f64 / 65536.0 - 2.0) * 3.0_f64.sqrt()
    }

    /// A derived, independent source (for one device's noise).
    pub fn fork(&mut self) -> Rng {
        Rng::new(self.next_u64())
    }
}

/// Sensor noise for many cells at a time: 1024 standard-normal values drawn
/// once from a seed, then picked ten bits at a time (six picks per draw of
/// the generator). A tactile array's hundreds of cells per frame cost a few
/// nanoseconds each; the values are Gaussian, the picks independent.
#[derive(Debug, Clone)]
pub struct NoiseTable {
    values: Box<[f64; 1024]>,
    rng: Rng,
    bits: u64,
    left: u32,
}

impl NoiseTable {
    /// A table and its picking source, from `rng` (which it forks).
    pub fn new(rng: &mut Rng) -> Self {
        let mut values = Box::new([0.0; 1024]);
        let mut fill = rng.fork();
        for v in values.iter_mut() {
            *v = fill.normal();
        }
        Self { values, rng: rng.fork(), bits: 0, left: 0 }
    }

    /// The next standard-normal value.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        let i = self.pick();
        self.values[i]
    }

    /// The index of the next value.
    #[inline]
    fn pick(&mut self) -> usize {
        if self.left == 0 {
            self.bits = self.rng.next_u64();
            self.left = 6;
        }
        let i = (self.bits & 1023) as usize;
        self.bits >>= 10;
        self.left -= 1;
        i
    }
}

/// A tactile array's cells as its electronics report them: the load (in
/// counts) plus the noise of a [`NoiseTable`] times `sigma`, clamped to
/// `0..=max` and rounded to a whole count. Most cells of a pad carry no
/// load, and an unloaded cell's reading is its noise alone: those readings
/// are computed once per table value, so such a cell costs one look-up,
/// bit for bit what the full computation gives. A whole unloaded row is
/// cheaper still: a run of a tape of 1088 such readings (independent draws)
/// from a random place, one pick per row instead of one per cell. So a run
/// sees at most 1024 different unloaded rows, and two rows of one frame
/// share shifted values now and then ((2n − 1)/1024 of the pairs for rows
/// of n cells: 1 % for 6, 2.4 % for 13). Below the conditions' thresholds (ten times the noise) none
/// of this reaches a condition; a recording's raw cells show it.
#[derive(Debug, Clone)]
pub struct CellNoise {
    table: NoiseTable,
    sigma: f64,
    max: f64,
    unloaded: Box<[f64; 1024]>,
    tape: Box<[f64; 1024 + MAX_RUN]>,
}

/// The longest row [`CellNoise::unloaded`] takes from the tape at once.
const MAX_RUN: usize = 64;

impl CellNoise {
    /// The cells' noise (standard deviation `sigma` counts, from `rng`,
    /// which it forks) and full scale `max` counts.
    pub fn new(rng: &mut Rng, sigma: f64, max: f64) -> Self {
        let table = NoiseTable::new(rng);
        let mut unloaded = Box::new([0.0; 1024]);
        for (u, v) in unloaded.iter_mut().zip(table.values.iter()) {
            *u = Self::quantise(0.0 + v * sigma, max);
        }
        let mut draws = NoiseTable::new(rng);
        let mut tape = Box::new([0.0; 1024 + MAX_RUN]);
        for t in tape.iter_mut() {
            *t = unloaded[draws.pick()];
        }
        Self { table, sigma, max, unloaded, tape }
    }

    /// One cell's reading for a load of `counts`, with noise if `noisy`.
    #[inline]
    pub fn cell(&mut self, counts: f64, noisy: bool) -> f64 {
        if !noisy {
            return Self::quantise(counts, self.max);
        }
        let i = self.table.pick();
        if counts == 0.0 {
            return self.unloaded[i];
        }
        Self::quantise(counts + self.table.values[i] * self.sigma, self.max)
    }

    /// Readings of cells that all carry no load (a row off the contact).
    #[inline]
    pub fn unloaded(&mut self, out: &mut [f64], noisy: bool) {
        if !noisy {
            out.fill(0.0);
        } else if out.len() <= MAX_RUN {
            let at = self.table.pick();
            out.copy_from_slice(&self.tape[at..at + out.len()]);
        } else {
            for cell in out {
                *cell = self.unloaded[self.table.pick()];
            }
        }
    }

    /// Clamped and rounded to a whole count, by a cast (in range after the
    /// clamp; far cheaper than `round`, which is a library call).
    #[inline]
    fn quantise(counts: f64, max: f64) -> f64 {
        ((counts.clamp(0.0, max) + 0.5) as u32) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::{CellNoise, NoiseTable, Rng};

    #[test]
    fn cell_noise_is_the_table_noise_rounded_whether_loaded_or_not() {
        let (mut cells, mut table) = (CellNoise::new(&mut Rng::new(3), 3.0, 4095.0), NoiseTable::new(&mut Rng::new(3)));
        for k in 0..5000 {
            let load = [0.0, 0.4, 17.3, 4094.0, 9000.0][k % 5];
            let expected = ((load + table.sample() * 3.0).clamp(0.0, 4095.0) + 0.5).floor();
            assert_eq!(cells.cell(load, true), expected, "load {load}");
        }
        assert_eq!(cells.cell(12.5, false), 13.0);
        // Unloaded rows: readings of the same distribution (the tape's
        // draws are the table's values, rounded as an unloaded cell's).
        let mut rows = CellNoise::new(&mut Rng::new(4), 3.0, 4095.0);
        let mut out = [f64::NAN; 13];
        let (mut n, mut sum, mut square, mut zeros) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..4000 {
            rows.unloaded(&mut out, true);
            for v in out {
                assert!(v == v.round() && (0.0..=4095.0).contains(&v));
                (n, sum, square) = (n + 1.0, sum + v, square + v * v);
                zeros += f64::from(u8::from(v == 0.0));
            }
        }
        // round(max(0, 3 N(0,1))): 0 with probability 0.566, mean Σₖ Q((k − ½)/3)
        // ≈ 1.19 — here of a tape of 1088 draws, so to a few of its
        // standard errors (0.05 each).
        assert!((zeros / n - 0.566).abs() < 0.05 && (sum / n - 1.19).abs() < 0.25, "{} {}", zeros / n, sum / n);
        assert!(square / n > 3.0, "the cells vary: {}", square / n);
        // Successive rows are different runs of the tape.
        let mut last = [f64::NAN; 13];
        let mut same = 0;
        for _ in 0..200 {
            rows.unloaded(&mut out, true);
            same += usize::from(out == last);
            last = out;
        }
        assert!(same < 5, "{same} of 200 rows repeated the one before");
        // Longer than a run: cell by cell.
        let mut long = [f64::NAN; 100];
        rows.unloaded(&mut long, true);
        assert!(long.iter().all(|v| v.is_finite() && *v >= 0.0) && long.iter().any(|v| *v > 0.0));
        rows.unloaded(&mut out, false);
        assert_eq!(out, [0.0; 13]);
        assert_eq!(cells.cell(-2.0, false), 0.0);
    }

    /// Unloaded cells by look-up (claimed bit for bit, commit ef3c780)
    /// against the computation the sims made before, a table draw per cell:
    /// `((load + σ·noise).clamp(0, max) + 0.5) as u32`, over random seeds,
    /// noise levels, full scales and loads (unloaded most, as on a pad):
    /// the same bits, loaded or not, noisy or not.
    #[test]
    fn a_looked_up_cell_is_the_computed_one_bit_for_bit() {
        let mut rng = Rng::new(61);
        for _ in 0..200 {
            let seed = rng.next_u64();
            let sigma = 0.1 + 20.0 * rng.uniform();
            let max = [4095.0, 3500.0, 255.0][(rng.next_u64() % 3) as usize];
            let (mut cells, mut table) =
                (CellNoise::new(&mut Rng::new(seed), sigma, max), NoiseTable::new(&mut Rng::new(seed)));
            for _ in 0..2000 {
                let load = match rng.next_u64() % 4 {
                    0 | 1 => 0.0,
                    2 => 50.0 * rng.uniform(),
                    _ => 1.2 * max * rng.uniform(),
                };
                let noisy = rng.uniform() < 0.9;
                let mut counts = load;
                if noisy {
                    counts += table.sample() * sigma;
                }
                let computed = ((counts.clamp(0.0, max) + 0.5) as u32) as f64;
                assert_eq!(cells.cell(load, noisy).to_bits(), computed.to_bits(), "load {load}, σ {sigma}");
            }
        }
    }

    #[test]
    fn the_noise_table_is_standard_normal_and_seeded() {
        let mut a = NoiseTable::new(&mut Rng::new(5));
        let mut b = NoiseTable::new(&mut Rng::new(5));
        let n = 60_000;
        let xs: Vec<f64> = (0..n).map(|_| a.sample()).collect();
        let ys: Vec<f64> = (0..n).map(|_| b.sample()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.05 && (var - 1.0).abs() < 0.1, "mean {mean}, variance {var}");
    }

    /// (That equal seeds give equal noise across runs is what the lockstep
    /// determinism tests check, in separate processes.)
    #[test]
    fn different_seeds_give_different_noise() {
        let (mut a, mut c) = (Rng::new(7), Rng::new(8));
        let xs: Vec<f64> = (0..100).map(|_| a.normal()).collect();
        let zs: Vec<f64> = (0..100).map(|_| c.normal()).collect();
        assert_ne!(xs, zs);
    }

    #[test]
    fn normal_and_noise_have_unit_variance() {
        let mut r = Rng::new(1);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let ys: Vec<f64> = (0..n).map(|_| r.noise()).collect();
        let var = ys.iter().map(|y| y * y).sum::<f64>() / n as f64;
        assert!((var - 1.0).abs() < 0.02, "noise variance {var}");
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
    }
}
