//! Reading a platform's sensors the way its hand controllers and transition
//! conditions need, shared by the platform bundles. No allocation.
//!
//! - [`TactileArray`] (Weiss DSA-style pressure grids, [`WEISS_6X14`] on the
//!   PG70, [`WEISS_6X13`] on the Barrett's fingertips): total force, contact
//!   area, centre of pressure ([`PadReading`]), and how much the pattern
//!   changed ([`pattern_change`]) — the slip signal; a condition comparing
//!   each frame with one reference keeps a [`PatternReference`].
//! - [`WrenchWatch`]: an external wrench against the one at a state's entry,
//!   a carried load allowed — the collision signal of a wrist sensor or a
//!   current-residual estimate.
//! - [`Debounce`]: consecutive agreeing samples.
//!
//! ```
//! use eima_sensing::WEISS_6X14;
//!
//! // A pad pressed evenly over its middle two rows at 1000 counts.
//! let mut cells = [0.0; 84];
//! cells[6 * 6..8 * 6].fill(1000.0);
//! let r = WEISS_6X14.read(&cells, 30.0);
//! assert_eq!(r.active, 12);
//! assert!(r.cop[1].abs() < 1e-12); // centred on the pad
//! ```

mod tactile;
mod wrench;

pub use tactile::{
    Debounce, MAX_CELLS, PadReading, PatternReference, TactileArray, WEISS_6X13, WEISS_6X14, pattern_change,
};
pub use wrench::WrenchWatch;
