//! The innovation `y − ŷ` a correction reports: a short list of numbers kept inline, so a
//! filter step does not allocate for it (docs/performance.md).

use serde::Serialize;
use smallvec::SmallVec;

/// Outputs held without allocation: the needle's full state, the largest fixed-size sensor of
/// the augmented path. Longer innovations go to the heap.
const INLINE: usize = 9;

/// The innovation `y − ŷ` of one correction, one value per sensor output. It reads as a slice
/// (`len`, indexing, `iter`), compares equal to a `Vec<f64>` or slice with the same values, and
/// serializes as a JSON list.
///
/// # Example
/// ```
/// use steer_observers::Innovation;
/// let nu = Innovation::from(&[0.5, -1.0][..]);
/// assert_eq!(nu.len(), 2);
/// assert_eq!(nu[1], -1.0);
/// assert_eq!(nu, vec![0.5, -1.0]);
/// assert_eq!(serde_json::to_string(&nu)?, "[0.5,-1.0]");
/// assert_eq!(nu.to_vec(), vec![0.5, -1.0]);
/// # Ok::<(), serde_json::Error>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Innovation(SmallVec<[f64; INLINE]>);

impl std::ops::Deref for Innovation {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.0
    }
}

impl From<&[f64]> for Innovation {
    fn from(values: &[f64]) -> Self {
        Self(SmallVec::from_slice(values))
    }
}

impl From<Vec<f64>> for Innovation {
    fn from(values: Vec<f64>) -> Self {
        Self(SmallVec::from_vec(values))
    }
}

impl FromIterator<f64> for Innovation {
    fn from_iter<I: IntoIterator<Item = f64>>(values: I) -> Self {
        Self(values.into_iter().collect())
    }
}

impl PartialEq<Vec<f64>> for Innovation {
    fn eq(&self, other: &Vec<f64>) -> bool {
        self.0.as_slice() == other.as_slice()
    }
}

impl PartialEq<[f64]> for Innovation {
    fn eq(&self, other: &[f64]) -> bool {
        self.0.as_slice() == other
    }
}

impl<'a> IntoIterator for &'a Innovation {
    type Item = &'a f64;
    type IntoIter = std::slice::Iter<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::Innovation;

    #[test]
    fn short_and_long_innovations_keep_their_values() {
        let short: Innovation = (0..3).map(f64::from).collect();
        assert_eq!(short, vec![0.0, 1.0, 2.0]);
        assert!(!short.0.spilled());
        let long: Innovation = (0..12).map(f64::from).collect();
        assert_eq!(long.len(), 12);
        assert!(long.0.spilled());
        assert_eq!(long, (0..12).map(f64::from).collect::<Vec<_>>());
    }
}
