//! Tactile arrays: layout, scale and what an image says.

/// A tactile array's layout and scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TactileArray {
    /// Rows (along the finger).
    pub rows: usize,
    /// Columns (across the finger).
    pub cols: usize,
    /// Cell pitch, m.
    pub pitch: f64,
    /// Pressure at full scale, Pa.
    pub full_scale_pa: f64,
    /// Counts at full scale.
    pub counts_at_full_scale: f64,
}

/// The Weiss pad of a PG70 finger: 6 × 14 cells of 3.4 mm (pitch **assumed**),
/// 250 kPa ≈ 3500 counts of 12 bits (PLATFORMS.md).
pub const WEISS_6X14: TactileArray =
    TactileArray { rows: 14, cols: 6, pitch: 0.0034, full_scale_pa: 250e3, counts_at_full_scale: 3500.0 };

/// The Weiss fingertip array the paper added to each Barrett finger: 6 × 13
/// cells (**assumed**, like the SDH distal pads), otherwise as [`WEISS_6X14`].
pub const WEISS_6X13: TactileArray = TactileArray { rows: 13, ..WEISS_6X14 };

/// The largest number of cells of any array here (for fixed-size buffers).
pub const MAX_CELLS: usize = 84;

/// What one array's image says.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PadReading {
    /// Total normal force, N (from the cells above the threshold).
    pub force: f64,
    /// Cells above the threshold.
    pub active: usize,
    /// Centre of pressure on the pad (across, along), m from its centre; zero without contact.
    pub cop: [f64; 2],
    /// The loaded cells' counts, summed.
    pub counts: f64,
}

impl PadReading {
    /// Whether the pad touches something: at least `min_cells` cells loaded
    /// and `min_force` in total.
    pub fn touches(&self, min_force: f64, min_cells: usize) -> bool {
        self.active >= min_cells && self.force >= min_force
    }

    /// The [`pattern_change`] that cell noise of standard deviation `sigma`
    /// counts alone gives between two images of this one's load: half the
    /// mean absolute difference of two noisy cells (2σ/√π) over the loaded
    /// cells, relative to their total. A light touch has few counts per
    /// cell, and its pattern wavers by this much without anything moving.
    pub fn pattern_noise(&self, sigma: f64) -> f64 {
        if self.counts <= 0.0 { 0.0 } else { sigma / std::f64::consts::PI.sqrt() * self.active as f64 / self.counts }
    }

    /// How far the centre of pressure lies from `other`'s, m.
    pub fn cop_distance(&self, other: &PadReading) -> f64 {
        (self.cop[0] - other.cop[0]).hypot(self.cop[1] - other.cop[1])
    }
}

impl TactileArray {
    /// Its number of cells.
    pub const fn cells(&self) -> usize {
        self.rows * self.cols
    }

    /// Force on one cell, N, for a reading in counts.
    #[inline]
    pub fn cell_force(&self, counts: f64) -> f64 {
        counts / self.counts_at_full_scale * self.full_scale_pa * self.pitch * self.pitch
    }

    /// Counts for a pressure, Pa (unclamped, unrounded).
    #[inline]
    pub fn counts(&self, pressure_pa: f64) -> f64 {
        pressure_pa / self.full_scale_pa * self.counts_at_full_scale
    }

    /// The centre of cell `index` (row-major, row 0 nearest the fingertip)
    /// on its pad, (across, along) in m from the pad's centre.
    #[inline]
    pub fn cell_center(&self, index: usize) -> [f64; 2] {
        let (row, col) = (index / self.cols, index % self.cols);
        [
            (col as f64 - 0.5 * (self.cols as f64 - 1.0)) * self.pitch,
            (row as f64 - 0.5 * (self.rows as f64 - 1.0)) * self.pitch,
        ]
    }

    /// Reads one image (counts); cells at or below `threshold` counts are unloaded.
    pub fn read(&self, cells: &[f64], threshold: f64) -> PadReading {
        let mut r = PadReading::default();
        let mut moment = [0.0; 2];
        // Row by row (the cells' centres as `cell_center` gives them, without
        // a division per cell).
        let (row_0, col_0) = (0.5 * (self.rows as f64 - 1.0), 0.5 * (self.cols as f64 - 1.0));
        // (Force is linear in counts: the sums are of counts, converted once.)
        for (row, row_cells) in cells[..self.cells().min(cells.len())].chunks(self.cols).enumerate() {
            let z = (row as f64 - row_0) * self.pitch;
            for (col, &c) in row_cells.iter().enumerate() {
                if c > threshold {
                    let x = (col as f64 - col_0) * self.pitch;
                    r.active += 1;
                    r.counts += c;
                    moment[0] += c * x;
                    moment[1] += c * z;
                }
            }
        }
        r.force = self.cell_force(r.counts);
        if r.force > 0.0 {
            r.cop = [moment[0] / r.counts, moment[1] / r.counts];
        }
        r
    }
}

/// How different two images are once each is normalised by its total: half
/// the sum of absolute differences of the normalised images (0: the same
/// pattern, 1: disjoint). A textured object sliding over the pad changes the
/// pattern while the force stays; a grip that only squeezes harder does not.
/// Cells at or below `threshold` count as unloaded. A condition that compares
/// every frame with one reference keeps a [`PatternReference`] instead.
pub fn pattern_change(now: &[f64], reference: &[f64], threshold: f64) -> f64 {
    let b = loaded_total(reference, threshold);
    let ib = 1.0 / b;
    difference(now, loaded_total(now, threshold), threshold, b, reference.iter().map(|y| loaded(*y, threshold) * ib))
}

/// A cell's load for [`pattern_change`]: its counts above `threshold`, else none.
#[inline]
fn loaded(c: f64, threshold: f64) -> f64 {
    if c > threshold { c } else { 0.0 }
}

/// The loaded cells' total.
fn loaded_total(cells: &[f64], threshold: f64) -> f64 {
    cells.iter().map(|c| loaded(*c, threshold)).sum()
}

/// [`pattern_change`]'s sum: `now` (its loaded total `a`) against a
/// reference of total `b`, given normalised.
fn difference(now: &[f64], a: f64, threshold: f64, b: f64, reference: impl Iterator<Item = f64>) -> f64 {
    if a <= 0.0 || b <= 0.0 {
        return if a == b { 0.0 } else { 1.0 };
    }
    let ia = 1.0 / a;
    0.5 * now.iter().zip(reference).map(|(x, y)| (loaded(*x, threshold) * ia - y).abs()).sum::<f64>()
}

/// An image kept as the reference of [`pattern_change`]s (up to
/// [`MAX_CELLS`] cells): its total and its normalised cells computed once,
/// so that a frame's comparison is two passes over its cells, not three
/// over both images. Gives what `pattern_change` gives, bit for bit.
#[derive(Debug, Clone, Copy)]
pub struct PatternReference {
    normalised: [f64; MAX_CELLS],
    len: usize,
    total: f64,
    threshold: f64,
}

impl Default for PatternReference {
    /// An empty image.
    fn default() -> Self {
        Self { normalised: [0.0; MAX_CELLS], len: 0, total: 0.0, threshold: 0.0 }
    }
}

impl PatternReference {
    /// `image` as the reference; cells at or below `threshold` unloaded.
    /// Only its first [`MAX_CELLS`] cells are kept (every array here has at
    /// most that many; a longer image would be compared by its start).
    pub fn new(image: &[f64], threshold: f64) -> Self {
        let image = &image[..image.len().min(MAX_CELLS)];
        let total = loaded_total(image, threshold);
        let inverse = 1.0 / total;
        let mut normalised = [0.0; MAX_CELLS];
        for (n, c) in normalised.iter_mut().zip(image) {
            *n = loaded(*c, threshold) * inverse;
        }
        Self { normalised, len: image.len(), total, threshold }
    }

    /// [`pattern_change`] from the reference to `now`.
    pub fn change(&self, now: &[f64]) -> f64 {
        let a = loaded_total(now, self.threshold);
        difference(now, a, self.threshold, self.total, self.normalised[..self.len].iter().copied())
    }

    /// [`change`](Self::change), given `now`'s [`PadReading`] read with the
    /// reference's threshold over all of `now` (its `counts` is the total
    /// the change normalises by): one pass over the cells fewer, the same
    /// result.
    pub fn change_read(&self, now: &[f64], reading: &PadReading) -> f64 {
        difference(now, reading.counts, self.threshold, self.total, self.normalised[..self.len].iter().copied())
    }
}

/// A count of consecutive agreeing samples (debouncing against noise).
#[derive(Debug, Clone, Copy, Default)]
pub struct Debounce {
    run: u32,
}

impl Debounce {
    /// Records one sample; whether `needed` consecutive ones agreed.
    pub fn update(&mut self, now: bool, needed: u32) -> bool {
        self.run = if now { self.run.saturating_add(1) } else { 0 };
        self.run >= needed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn force_and_centre_of_pressure_of_a_patch() {
        let a = WEISS_6X14;
        let mut cells = [2.0; 84];
        for c in 0..a.cols {
            cells[6 * a.cols + c] = 1000.0;
            cells[7 * a.cols + c] = 1000.0;
        }
        let r = a.read(&cells, 20.0);
        assert_eq!(r.active, 12);
        assert!((r.force - 12.0 * a.cell_force(1000.0)).abs() < 1e-12);
        assert!(r.cop[0].abs() < 1e-12 && r.cop[1].abs() < 1e-12, "{:?}", r.cop);
        let mut up = [0.0; 84];
        up[7 * a.cols..9 * a.cols].copy_from_slice(&cells[6 * a.cols..8 * a.cols]);
        let r2 = a.read(&up, 20.0);
        assert!((r2.cop_distance(&r) - a.pitch).abs() < 1e-12);
        assert!(pattern_change(&up, &cells, 20.0) > 0.4);
        assert!((r.pattern_noise(3.0) - 3.0 / std::f64::consts::PI.sqrt() / 1000.0).abs() < 1e-12);
        let doubled: Vec<f64> = cells.iter().map(|c| c * 2.0).collect();
        assert!(pattern_change(&doubled, &cells, 20.0) < 1e-12);
        // A kept reference gives the very same numbers.
        let empty = [0.0; 84];
        let pairs: [(&[f64], &[f64]); 4] = [(&up, &cells), (&doubled, &cells), (&cells, &up), (&empty, &cells)];
        for (now, reference) in pairs {
            let kept = PatternReference::new(reference, 20.0);
            assert_eq!(kept.change(now).to_bits(), pattern_change(now, reference, 20.0).to_bits());
            let read = a.read(now, 20.0);
            assert_eq!(kept.change_read(now, &read).to_bits(), kept.change(now).to_bits());
        }
        assert_eq!(PatternReference::new(&[0.0; 84], 20.0).change(&[0.0; 84]), 0.0);
    }

    /// The row-by-row reading of counts is the cell-by-cell definition (each
    /// cell's force at its centre), on an irregular image, to rounding.
    #[test]
    fn a_reading_is_the_sum_over_the_cells_at_their_centres() {
        for a in [WEISS_6X14, WEISS_6X13] {
            let cells: Vec<f64> = (0..a.cells()).map(|i| ((i * 37 + 11) % 97) as f64 * 13.0).collect();
            let (mut force, mut mx, mut mz, mut active) = (0.0, 0.0, 0.0, 0);
            for (i, &c) in cells.iter().enumerate().filter(|(_, c)| **c > 200.0) {
                let f = a.cell_force(c);
                let [x, z] = a.cell_center(i);
                (force, mx, mz, active) = (force + f, mx + f * x, mz + f * z, active + 1);
            }
            let r = a.read(&cells, 200.0);
            assert_eq!(r.active, active);
            assert!((r.force - force).abs() <= 1e-12 * force, "{} vs {force}", r.force);
            assert!((r.cop[0] - mx / force).abs() < 1e-15 && (r.cop[1] - mz / force).abs() < 1e-15, "{:?}", r.cop);
        }
    }

    /// A small seeded generator (SplitMix64) for the random images below;
    /// this crate depends on no random source.
    struct Random(u64);

    impl Random {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
        }

        /// An image of `n` cells as a pad gives them: noise in most cells,
        /// a patch of load in some, now and then nothing at all.
        fn image(&mut self, n: usize) -> Vec<f64> {
            let kind = self.uniform();
            let (lo, hi) = ((self.uniform() * n as f64) as usize, (self.uniform() * n as f64) as usize);
            (0..n)
                .map(|i| {
                    let noise = (3.0 * self.uniform()).floor();
                    if kind < 0.05 {
                        0.0
                    } else if (lo.min(hi)..=lo.max(hi)).contains(&i) || kind > 0.9 {
                        (4095.0 * self.uniform()).floor()
                    } else {
                        noise
                    }
                })
                .collect()
        }
    }

    /// `pattern_change` before its totals were shared (the definition).
    fn plain_pattern_change(now: &[f64], reference: &[f64], threshold: f64) -> f64 {
        let keep = |c: f64| if c > threshold { c } else { 0.0 };
        let a: f64 = now.iter().map(|c| keep(*c)).sum();
        let b: f64 = reference.iter().map(|c| keep(*c)).sum();
        if a <= 0.0 || b <= 0.0 {
            return if a == b { 0.0 } else { 1.0 };
        }
        let (ia, ib) = (1.0 / a, 1.0 / b);
        0.5 * now.iter().zip(reference).map(|(x, y)| (keep(*x) * ia - keep(*y) * ib).abs()).sum::<f64>()
    }

    /// The kept reference and the reading's total (claimed bit for bit,
    /// commits ef3c780, dbee61d and 9febaef) against the definition, over
    /// random images of both arrays and random thresholds: the same bits.
    #[test]
    fn a_kept_reference_changes_as_the_definition_bit_for_bit() {
        let mut rng = Random(67);
        for k in 0..20_000 {
            let a = if k % 2 == 0 { WEISS_6X14 } else { WEISS_6X13 };
            let (now, reference) = (rng.image(a.cells()), rng.image(a.cells()));
            let threshold = [0.0, 2.0, 20.0, 200.0 * rng.uniform()][k % 4];
            let plain = plain_pattern_change(&now, &reference, threshold);
            assert_eq!(pattern_change(&now, &reference, threshold).to_bits(), plain.to_bits());
            let kept = PatternReference::new(&reference, threshold);
            assert_eq!(kept.change(&now).to_bits(), plain.to_bits(), "image {k}");
            let read = a.read(&now, threshold);
            assert_eq!(kept.change_read(&now, &read).to_bits(), plain.to_bits(), "image {k}");
        }
    }

    /// The reading as counts converted once (claimed equal to rounding,
    /// commit dbee61d) against the cell-by-cell definition it replaced
    /// (each loaded cell's force at its centre), over random images and
    /// thresholds: the same cells, force to 1e-12 of itself, centre of
    /// pressure to 1e-15 m.
    #[test]
    fn a_reading_is_the_cell_by_cell_definition_to_rounding_on_random_images() {
        let mut rng = Random(71);
        for k in 0..20_000 {
            let a = if k % 2 == 0 { WEISS_6X14 } else { WEISS_6X13 };
            let cells = rng.image(a.cells());
            let threshold = [2.0, 20.0, 500.0 * rng.uniform()][k % 3];
            let mut plain = PadReading::default();
            let mut moment = [0.0; 2];
            for (i, &c) in cells.iter().enumerate() {
                if c > threshold {
                    let f = a.cell_force(c);
                    let [x, z] = a.cell_center(i);
                    plain.force += f;
                    plain.active += 1;
                    plain.counts += c;
                    moment[0] += f * x;
                    moment[1] += f * z;
                }
            }
            if plain.force > 0.0 {
                plain.cop = [moment[0] / plain.force, moment[1] / plain.force];
            }
            let r = a.read(&cells, threshold);
            assert_eq!((r.active, r.counts.to_bits()), (plain.active, plain.counts.to_bits()), "image {k}");
            assert!((r.force - plain.force).abs() <= 1e-12 * plain.force, "image {k}: {} vs {}", r.force, plain.force);
            assert!(r.cop_distance(&plain) <= 1e-15, "image {k}: {:?} vs {:?}", r.cop, plain.cop);
        }
    }
}
