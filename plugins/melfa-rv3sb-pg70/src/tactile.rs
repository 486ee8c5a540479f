//! Reading a Weiss tactile image: total force, contact area and centre of
//! pressure, the signals the hand controllers and the grasp conditions use.

use crate::spec::{WEISS_CELLS, cell_center, cell_force};

/// What one pad's image says.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PadReading {
    /// Total normal force, N (from the cells above the threshold).
    pub force: f64,
    /// Cells above the threshold.
    pub active: usize,
    /// Centre of pressure on the pad, grasp-frame x and z, m (zero without contact).
    pub cop: [f64; 2],
}

impl PadReading {
    /// Reads one pad's 84 cell values (counts); cells at or below
    /// `threshold` counts are taken as unloaded.
    pub fn new(cells: &[f64], threshold: f64) -> Self {
        let mut r = PadReading::default();
        let mut moment = [0.0; 2];
        for (i, &c) in cells.iter().take(WEISS_CELLS).enumerate() {
            if c > threshold {
                let f = cell_force(c);
                let [x, z] = cell_center(i);
                r.force += f;
                r.active += 1;
                moment[0] += f * x;
                moment[1] += f * z;
            }
        }
        if r.force > 0.0 {
            r.cop = [moment[0] / r.force, moment[1] / r.force];
        }
        r
    }

    /// Whether the pad touches something: at least `min_cells` cells loaded
    /// and `min_force` in total.
    pub fn touches(&self, min_force: f64, min_cells: usize) -> bool {
        self.active >= min_cells && self.force >= min_force
    }
}

/// How different two images are once each is normalised by its total:
/// half the sum of absolute differences of the normalised images (0: the
/// same pattern, 1: disjoint). A textured object sliding over the pad
/// changes the pattern while the force stays; a grip that only squeezes
/// harder does not.
pub fn pattern_change(now: &[f64], reference: &[f64], threshold: f64) -> f64 {
    let sum = |cells: &[f64]| cells.iter().filter(|c| **c > threshold).sum::<f64>();
    let (a, b) = (sum(now), sum(reference));
    if a <= 0.0 || b <= 0.0 {
        return if a == b { 0.0 } else { 1.0 };
    }
    let keep = |c: f64| if c > threshold { c } else { 0.0 };
    0.5 * now.iter().zip(reference).map(|(x, y)| (keep(*x) / a - keep(*y) / b).abs()).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{WEISS_COLS, WEISS_PITCH};

    #[test]
    fn force_and_centre_of_pressure_of_a_patch() {
        let mut cells = [2.0; WEISS_CELLS];
        // Two rows (6 and 7) fully loaded at 1000 counts, plus noise elsewhere.
        for c in 0..WEISS_COLS {
            cells[6 * WEISS_COLS + c] = 1000.0;
            cells[7 * WEISS_COLS + c] = 1000.0;
        }
        let r = PadReading::new(&cells, 20.0);
        assert_eq!(r.active, 12);
        assert!((r.force - 12.0 * cell_force(1000.0)).abs() < 1e-12);
        assert!(r.cop[0].abs() < 1e-12 && r.cop[1].abs() < 1e-12, "{:?}", r.cop);
        // Shift the patch one row up: the centre of pressure moves one pitch.
        let mut up = [0.0; WEISS_CELLS];
        up[7 * WEISS_COLS..9 * WEISS_COLS].copy_from_slice(&cells[6 * WEISS_COLS..8 * WEISS_COLS]);
        let r2 = PadReading::new(&up, 20.0);
        assert!((r2.cop[1] - r.cop[1] - WEISS_PITCH).abs() < 1e-12);
        assert!(pattern_change(&up, &cells, 20.0) > 0.4);
        let doubled: Vec<f64> = cells.iter().map(|c| c * 2.0).collect();
        assert!(pattern_change(&doubled, &cells, 20.0) < 1e-12);
    }
}
