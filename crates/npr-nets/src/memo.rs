//! A one-entry memo for host-side work that training repeats with the same input.
//!
//! Sampling at rest ([`crate::SamplingFrame::Rest`]) makes the extractor's FPS levels and the
//! applier's keypoint neighbourhoods the same for every pose of a source: recomputing them took
//! a tenth of a training step (kiddo's k-d tree queries in the perf profile of
//! docs/benchmarks.md, "Fused layers"). The memo compares the whole input, so a different
//! input is never served a stale result.

use std::sync::{Arc, Mutex};

/// The result of the last computation together with its input. Clones share the entry.
#[derive(Clone, Debug)]
pub(crate) struct LastResult<K, V>(Arc<Mutex<Option<(K, V)>>>);

impl<K, V> Default for LastResult<K, V> {
    fn default() -> Self {
        Self(Arc::new(Mutex::new(None)))
    }
}

impl<K: PartialEq, V: Clone> LastResult<K, V> {
    /// The stored result if it was computed from an equal `key`, else `compute(&key)`, stored.
    pub(crate) fn get_or_try<E>(
        &self,
        key: K,
        compute: impl FnOnce(&K) -> Result<V, E>,
    ) -> Result<V, E> {
        // A panic elsewhere while the lock was held leaves either the old entry or none.
        let mut slot = self
            .0
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if let Some((stored, value)) = slot.as_ref()
            && *stored == key
        {
            return Ok(value.clone());
        }
        let value = compute(&key)?;
        *slot = Some((key, value.clone()));
        Ok(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recomputes_only_for_another_key() {
        let memo = LastResult::<Vec<f64>, usize>::default();
        let mut calls = 0;
        let mut get = |key: Vec<f64>| {
            memo.get_or_try::<()>(key, |k| {
                calls += 1;
                Ok(k.len())
            })
            .unwrap()
        };
        assert_eq!(get(vec![1.0, 2.0]), 2);
        assert_eq!(get(vec![1.0, 2.0]), 2);
        assert_eq!(get(vec![1.0]), 1);
        assert_eq!(get(vec![1.0, 2.0]), 2);
        assert_eq!(calls, 3);
    }

    #[test]
    fn a_failed_computation_stores_nothing() {
        let memo = LastResult::<u8, u8>::default();
        assert!(memo.get_or_try(1, |_| Err("no")).is_err());
        assert_eq!(memo.get_or_try::<()>(1, |_| Ok(7)), Ok(7));
    }
}
