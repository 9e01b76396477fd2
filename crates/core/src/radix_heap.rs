//! A monotone radix heap: a min-priority queue for Dijkstra-like searches
//! whose popped keys never decrease (a consistent A* key). Keys are `u64`;
//! non-negative `f64` keys go in as their bits, which order as the numbers
//! do. An entry sits in the bucket named by the highest bit where its key
//! differs from the last key popped, so each entry moves down at most 64
//! times in its life and a pop costs O(1) amortised, against a binary
//! heap's O(log n) cache misses. Ties pop in no particular order.

/// The queue: entries `(key, value)`.
#[derive(Debug, Clone)]
pub struct RadixHeap {
    buckets: Vec<Vec<(u64, u32)>>,
    last: u64,
    len: usize,
}

impl Default for RadixHeap {
    fn default() -> Self {
        RadixHeap { buckets: (0..65).map(|_| Vec::new()).collect(), last: 0, len: 0 }
    }
}

impl RadixHeap {
    /// Empties the queue, keeping its memory; the next keys may be any.
    pub fn clear(&mut self) {
        self.buckets.iter_mut().for_each(Vec::clear);
        self.last = 0;
        self.len = 0;
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn bucket(&self, key: u64) -> usize {
        (64 - (key ^ self.last).leading_zeros()) as usize
    }

    /// Adds an entry. `key` must be at least the last key popped (debug
    /// builds check it); a smaller one would break the order.
    pub fn push(&mut self, key: u64, value: u32) {
        debug_assert!(key >= self.last, "radix heap keys must not decrease: {key} < {}", self.last);
        let b = self.bucket(key.max(self.last));
        self.buckets[b].push((key.max(self.last), value));
        self.len += 1;
    }

    /// Removes and returns an entry with the least key.
    pub fn pop(&mut self) -> Option<(u64, u32)> {
        if self.len == 0 {
            return None;
        }
        if self.buckets[0].is_empty() {
            let i = self.buckets.iter().position(|b| !b.is_empty())?;
            let min = self.buckets[i].iter().map(|e| e.0).min()?;
            self.last = min;
            // Every entry of bucket i now differs from `last` below bit i:
            // each moves to a lower bucket, and bucket i keeps its memory.
            let mut moved = std::mem::take(&mut self.buckets[i]);
            for &(k, v) in &moved {
                let b = self.bucket(k);
                self.buckets[b].push((k, v));
            }
            moved.clear();
            self.buckets[i] = moved;
        }
        self.len -= 1;
        self.buckets[0].pop()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    #[test]
    fn pops_in_the_order_a_binary_heap_does_under_monotone_pushes() {
        let mut rng = crate::rng::Rng::new(7);
        let (mut radix, mut heap) = (RadixHeap::default(), BinaryHeap::new());
        let mut last = 0u64;
        for round in 0..20_000 {
            if round % 3 != 2 || heap.is_empty() {
                let k = last + rng.below(1000);
                radix.push(k, round);
                heap.push(Reverse(k));
            } else {
                let (k, _) = radix.pop().unwrap();
                let Reverse(want) = heap.pop().unwrap();
                assert_eq!(k, want, "round {round}");
                last = k;
            }
            assert_eq!(radix.len(), heap.len());
        }
        while let Some(Reverse(want)) = heap.pop() {
            assert_eq!(radix.pop().unwrap().0, want);
        }
        assert!(radix.pop().is_none() && radix.is_empty());
    }

    #[test]
    fn float_bits_order_as_the_numbers() {
        let mut radix = RadixHeap::default();
        for (i, x) in [3.5f64, 0.0, 1e-9, 2.25, 1e6].iter().enumerate() {
            radix.push(x.to_bits(), i as u32);
        }
        let order: Vec<u32> = std::iter::from_fn(|| radix.pop().map(|e| e.1)).collect();
        assert_eq!(order, vec![1, 2, 3, 0, 4]);
    }
}
