//! Per-cell stamps for tables reused from one query to the next: a cell's
//! value belongs to the current query where its stamp is the query's, so
//! starting a query clears nothing (the lazy set-up searches and the
//! search's frontier all use them).

/// Per-cell stamps: a value is the current query's where its stamp is, so
/// starting a query costs O(1) instead of clearing every cell.
#[derive(Debug, Clone, Default)]
pub struct Stamps {
    stamp: Vec<u32>,
    epoch: u32,
}

impl Stamps {
    /// Starts a query over `n` cells; true when the arrays must be resized.
    pub fn next_query(&mut self, n: usize) -> bool {
        let resized = self.stamp.len() != n;
        if resized {
            // Zeroed allocations: the pages a query never touches are never mapped.
            self.stamp = vec![0; n];
            self.epoch = 0;
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.fill(0);
            self.epoch = 1;
        }
        resized
    }

    #[inline]
    pub fn has(&self, i: usize) -> bool {
        self.stamp[i] == self.epoch
    }

    #[inline]
    pub fn set(&mut self, i: usize) {
        self.stamp[i] = self.epoch;
    }
}
