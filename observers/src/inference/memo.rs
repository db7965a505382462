//! Exact reuse of a repeated covariance update. A linear time-invariant model sampled at a fixed
//! interval drives its covariance to a fixed point, or to a short cycle of rounding: after a
//! transient (180 steps for the 4-state constant-velocity model at Δt = 0.1 s) the Riccati
//! recursion repeats its inputs to the bit, so its outputs repeat too. A memo keeps the inputs'
//! bits and the outputs of the last [`MEMO_UPDATES`] updates and hands the outputs back when an
//! update's inputs are those of a stored one to the bit. Nothing is approximated: an update is a
//! pure function of its inputs, so a reused one is the one that would have been computed,
//! including its definiteness check, which the stored covariance passed
//! (docs/design/inference-core.md, "Repeated updates").
//!
//! A model whose inputs never repeat (anything nonlinear, or a varying interval) pays a scan of
//! the stored updates' first values and, one update in [`PROBE_PERIOD`], a copy of the update.

/// Misses after a reuse that a memo stores each (the other updates of a cycle of rounding); later
/// misses, and those before any reuse, are stored one in [`PROBE_PERIOD`].
pub const EAGER_MISSES: u32 = 4;

/// While probing, a memo stores one update in this many.
pub const PROBE_PERIOD: u32 = 32;

/// The smallest state for which the EKF keeps memos. Below it, comparing and copying cost about
/// as much as the update or more: instructions per predict + correct step at steady state,
/// plain against reusing (callgrind on `observers/examples/memo_sizes.rs`, a chain of
/// integrators with one state measured per output): 2 states and 1 output 470 against 673, 3
/// and 1 922 against 969, 3 and 2 1219 against 1054, 4 and 2 1981 against 1145, 6 and 3 7226
/// against 2163, 10 and 9 32 547 against 7582.
pub const MEMO_MIN_STATES: usize = 4;

/// Updates a memo keeps. In floating point the Riccati recursion settles to a fixed point or to
/// a short cycle of rounding: over 400 combinations of `Q` and `R` for the 2-state
/// constant-velocity model, 362 settled to one covariance, 30 to a cycle of 2, 7 to cycles of
/// 3 to 5 and one to a cycle of 10 (docs/design/inference-core.md). A memo of this many updates
/// reuses any cycle up to its length.
pub const MEMO_UPDATES: usize = 8;

/// One stored update: its inputs' shape and bits, and its outputs.
#[derive(Debug, Clone, Default)]
pub(crate) struct Slot<V> {
    /// The inputs' shape (state size, second size), checked before the bits.
    shape: (usize, usize),
    /// The inputs' bits, concatenated.
    bits: Vec<u64>,
    /// What the update computed from them.
    pub(crate) value: V,
}

impl<V> Slot<V> {
    /// Whether `parts` (of `shape`) are this slot's inputs to the bit.
    fn holds(&self, shape: (usize, usize), parts: [&[f64]; 3]) -> bool {
        let mut same = self.shape == shape;
        let mut stored = self.bits.as_slice();
        for part in parts {
            match stored.split_at_checked(part.len()) {
                Some((these, rest)) if same => {
                    same = same_bits(part, these);
                    stored = rest;
                }
                _ => same = false,
            }
        }
        same && stored.is_empty()
    }
}

/// The last [`MEMO_UPDATES`] updates of one kind, with the counts behind the storing policy.
#[derive(Debug, Clone, Default)]
pub(crate) struct Ring<V> {
    slots: Vec<Slot<V>>,
    /// For each slot, the bits of its first input value (a miss is found by them alone).
    firsts: Vec<u64>,
    /// For each slot, the slot reused right after it last time: a cycle of updates is followed
    /// slot to slot without a search.
    successor: Vec<Option<usize>>,
    /// The slot reused by the update before, if it was reused.
    last: Option<usize>,
    /// The slot the next stored update replaces once all are used.
    next: usize,
    /// Misses since the last reuse.
    misses: u32,
    /// Updates reused.
    reuses: u64,
}

impl<V: Default> Ring<V> {
    /// The slot whose inputs are `parts` (of `shape`) to the bit; counts the reuse or the miss.
    /// The slot after the last reused one is tried first; the others only when their first value
    /// has the bits of `parts`' first (a miss costs a scan of [`MEMO_UPDATES`] words).
    pub(crate) fn find(&mut self, shape: (usize, usize), parts: [&[f64]; 3]) -> Option<usize> {
        let first = parts[0].first().map_or(0, |v| v.to_bits());
        let mut found = self
            .last
            .and_then(|l| self.successor.get(l).copied().flatten())
            .filter(|&e| {
                self.slots
                    .get(e)
                    .is_some_and(|slot| slot.holds(shape, parts))
            });
        if found.is_none() {
            for (i, &f) in self.firsts.iter().enumerate() {
                if f == first
                    && self
                        .slots
                        .get(i)
                        .is_some_and(|slot| slot.holds(shape, parts))
                {
                    found = Some(i);
                    break;
                }
            }
        }
        match found {
            Some(j) => {
                self.reuses += 1;
                self.misses = 0;
                if let Some(slot) = self.last.and_then(|l| self.successor.get_mut(l)) {
                    *slot = Some(j);
                }
            }
            None => self.misses = self.misses.saturating_add(1),
        }
        self.last = found;
        found
    }

    /// After a miss: a slot holding `parts` as its inputs, for the caller to write the outputs
    /// into, when the policy stores this update; none otherwise, and the stored updates stay as
    /// they were. Stored: a memo's first update, every miss up to [`EAGER_MISSES`] after a
    /// reuse (the other updates of a cycle), and one miss in [`PROBE_PERIOD`] (a covariance
    /// that has not settled yet, or never will: a nonlinear model pays a store in that many
    /// updates).
    pub(crate) fn claim(&mut self, shape: (usize, usize), parts: [&[f64]; 3]) -> Option<usize> {
        if !self.stores_next() {
            return None;
        }
        let index = if self.slots.len() < MEMO_UPDATES {
            self.slots.push(Slot::default());
            self.firsts.push(0);
            self.successor.push(None);
            self.slots.len() - 1
        } else {
            let index = self.next % MEMO_UPDATES;
            self.next = (index + 1) % MEMO_UPDATES;
            index
        };
        // the slot's old successor and every link to it described another update
        for link in &mut self.successor {
            if *link == Some(index) {
                *link = None;
            }
        }
        *self.successor.get_mut(index)? = None;
        *self.firsts.get_mut(index)? = parts[0].first().map_or(0, |v| v.to_bits());
        let slot = self.slots.get_mut(index)?;
        slot.shape = shape;
        slot.bits.clear();
        for part in parts {
            slot.bits.extend(part.iter().map(|v| v.to_bits()));
        }
        Some(index)
    }

    /// Whether [`Ring::claim`] would store the update after this miss (so that a caller collects
    /// what it would store only then).
    pub(crate) fn stores_next(&self) -> bool {
        let first = self.reuses == 0 && self.misses == 1;
        let after_reuse = self.reuses > 0 && self.misses <= EAGER_MISSES;
        first || after_reuse || self.misses.is_multiple_of(PROBE_PERIOD)
    }

    /// The outputs stored in slot `index`.
    pub(crate) fn value(&self, index: usize) -> Option<&V> {
        self.slots.get(index).map(|slot| &slot.value)
    }

    /// The outputs stored in slot `index`, to write.
    pub(crate) fn value_mut(&mut self, index: usize) -> Option<&mut V> {
        self.slots.get_mut(index).map(|slot| &mut slot.value)
    }

    /// Updates reused so far.
    pub(crate) fn reuses(&self) -> u64 {
        self.reuses
    }
}

/// Whether `values` have the bits `bits` (of the same length). The differences are OR-ed
/// without an early exit, so the loop vectorizes: a hit compares every value anyway, and the
/// inputs are a few dozen values.
fn same_bits(values: &[f64], bits: &[u64]) -> bool {
    // a miss usually differs at the first value: no need to compare the rest
    if values.len() != bits.len() || values.first().map(|v| v.to_bits()) != bits.first().copied() {
        return false;
    }
    let ((values, values_rest), (bits, bits_rest)) =
        (values.as_chunks::<4>(), bits.as_chunks::<4>());
    let mut differ = [0u64; 4];
    for (v, b) in values.iter().zip(bits) {
        for lane in 0..4 {
            differ[lane] |= v[lane].to_bits() ^ b[lane];
        }
    }
    let rest = values_rest
        .iter()
        .zip(bits_rest)
        .fold(0, |d, (v, b)| d | (v.to_bits() ^ b));
    (differ[0] | differ[1] | differ[2] | differ[3] | rest) == 0
}

/// Copies `from` into `to`, reusing `to`'s allocation.
pub(crate) fn keep(to: &mut Vec<f64>, from: &[f64]) {
    to.clear();
    to.extend_from_slice(from);
}

/// What a Joseph-form correction computes from `P`, `H` and `R` alone.
#[derive(Debug, Clone, Default)]
pub(crate) struct CorrectionOutputs {
    /// `P Hᵀ` (D × M, column-major).
    pub(crate) pht: Vec<f64>,
    /// The innovation's Cholesky factor as nalgebra stores it (M × M).
    pub(crate) innovation: Vec<f64>,
    /// `ln det S`.
    pub(crate) ln_det: f64,
    /// The gain (D × M).
    pub(crate) gain: Vec<f64>,
    /// The updated covariance (D × D), once an accepted update computed and checked it.
    pub(crate) updated: Vec<f64>,
}

/// The last Joseph-form corrections of one sensor ([`crate::inference::correct_reusing`]), up
/// to [`MEMO_UPDATES`]: their inputs' bits (`P`, `H`, `R`) and what depends on them alone
/// (`P Hᵀ`, the innovation's factor and log-determinant, the gain and the updated covariance).
///
/// # Example
/// A constant-velocity filter at a fixed interval: once its covariance has settled, every
/// correction is reused, and the numbers are those of [`crate::inference::correct`]:
/// ```
/// use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
/// use steer_observers::inference::{correct, correct_reusing, predict_covariance, CorrectionMemo, Factor};
/// let (a, h, q) = (Matrix2::new(1.0, 1.0, 0.0, 1.0), Matrix1x2::new(1.0, 0.0), Matrix2::identity() * 0.01);
/// let (mut x, mut p) = (Vector2::zeros(), Matrix2::identity());
/// let (mut x2, mut p2) = (x, p);
/// let mut memo = CorrectionMemo::default();
/// for k in 0..300 {
///     (x, p) = (a * x, predict_covariance(&p, &a, &q)?);
///     (x2, p2) = (a * x2, predict_covariance(&p2, &a, &q)?);
///     let y = Vector1::new(0.1 * k as f64);
///     let (f, f2) = (Factor::new(y - h * x, h, Matrix1::new(0.1))?, Factor::new(y - h * x2, h, Matrix1::new(0.1))?);
///     correct(&mut x, &mut p, &f, None)?;
///     correct_reusing(&mut x2, &mut p2, &f2, None, &mut memo)?;
/// }
/// assert_eq!((x, p), (x2, p2)); // to the bit
/// assert!(memo.reuses() > 200);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct CorrectionMemo {
    pub(crate) ring: Ring<CorrectionOutputs>,
}

impl CorrectionMemo {
    /// How many corrections reused a stored update.
    pub fn reuses(&self) -> u64 {
        self.ring.reuses()
    }
}

/// What a covariance prediction computes: `A P Aᵀ + Q` and `P Aᵀ`.
#[derive(Debug, Clone, Default)]
pub(crate) struct PredictionOutputs {
    /// `A P Aᵀ + Q`, symmetrized and checked.
    pub(crate) cov: Vec<f64>,
    /// `P Aᵀ`.
    pub(crate) cross: Vec<f64>,
}

/// The last covariance predictions ([`crate::inference::predict_covariance_and_cross_reusing`]),
/// up to [`MEMO_UPDATES`]: their inputs' bits (`P`, `A`, `Q`) and their outputs
/// (`A P Aᵀ + Q` and `P Aᵀ`).
///
/// # Example
/// ```
/// use nalgebra::Matrix2;
/// use steer_observers::inference::{predict_covariance_and_cross_reusing, PredictionMemo};
/// let (a, q) = (Matrix2::new(1.0, 0.1, 0.0, 1.0), Matrix2::identity() * 0.01);
/// let mut memo = PredictionMemo::default();
/// let first = predict_covariance_and_cross_reusing(&Matrix2::identity(), &a, &q, &mut memo)?;
/// let again = predict_covariance_and_cross_reusing(&Matrix2::identity(), &a, &q, &mut memo)?;
/// assert_eq!((first.cov, first.cross), (again.cov, again.cross));
/// assert_eq!(memo.reuses(), 1);
/// # Ok::<(), steer_observers::inference::InferenceError>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct PredictionMemo {
    pub(crate) ring: Ring<PredictionOutputs>,
}

impl PredictionMemo {
    /// How many predictions reused a stored one.
    pub fn reuses(&self) -> u64 {
        self.ring.reuses()
    }
}
