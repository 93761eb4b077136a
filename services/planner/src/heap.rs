//! An indexed binary min-heap over vertex ids with two-part keys: insert, change key and
//! remove any vertex in O(log n), no queue scans and no stale entries.

/// A two-part priority in fixed-point cost units, compared lexicographically (D* Lite's
/// [k1; k2]); exact, so ties are real ties.
pub(crate) type Key = [u64; 2];

/// Whether `a` sorts before `b` (lexicographic).
#[inline]
pub(crate) fn key_less(a: Key, b: Key) -> bool {
    a < b
}

const ABSENT: u32 = u32::MAX;

/// The heap. `pos[v]` is the slot of vertex `v` in `heap`, or `ABSENT`.
#[derive(Debug, Clone)]
pub(crate) struct IndexedHeap {
    heap: Vec<(Key, u32)>,
    pos: Vec<u32>,
}

impl IndexedHeap {
    /// An empty heap for vertices `0 .. n` (n < 2^32 - 1, guaranteed by
    /// `GridGeometry::MAX_CELLS`).
    pub fn new(n: usize) -> IndexedHeap {
        IndexedHeap {
            heap: Vec::new(),
            pos: vec![ABSENT; n],
        }
    }

    /// Number of queued vertices.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Whether `v` is queued.
    #[cfg(test)]
    pub fn contains(&self, v: usize) -> bool {
        self.pos.get(v).is_some_and(|&p| p != ABSENT)
    }

    /// The smallest key, [inf; inf] when empty (as in D* Lite's `U.TopKey()`).
    #[inline]
    pub fn top_key(&self) -> Key {
        self.heap.first().map_or([u64::MAX, u64::MAX], |e| e.0)
    }

    /// The vertex with the smallest key.
    #[inline]
    pub fn top(&self) -> Option<usize> {
        self.heap.first().map(|e| e.1 as usize)
    }

    /// Removes and returns the vertex with the smallest key.
    pub fn pop(&mut self) -> Option<(usize, Key)> {
        let (key, v) = *self.heap.first()?;
        self.remove(v as usize);
        Some((v as usize, key))
    }

    /// Inserts `v` with `key`, or changes its key if it is queued. Ids outside `0 .. n` are
    /// ignored.
    pub fn push_or_update(&mut self, v: usize, key: Key) {
        let Some(&p) = self.pos.get(v) else {
            return;
        };
        if p == ABSENT {
            let slot = self.heap.len();
            self.heap.push((key, v as u32));
            self.pos[v] = slot as u32;
            self.sift_up(slot);
        } else {
            let slot = p as usize;
            let old = self.heap[slot].0;
            self.heap[slot].0 = key;
            if key_less(key, old) {
                self.sift_up(slot);
            } else {
                self.sift_down(slot);
            }
        }
    }

    /// Removes `v` if it is queued.
    pub fn remove(&mut self, v: usize) {
        let Some(&p) = self.pos.get(v) else {
            return;
        };
        if p == ABSENT {
            return;
        }
        let slot = p as usize;
        let last = self.heap.len() - 1;
        self.heap.swap(slot, last);
        self.heap.pop();
        self.pos[v] = ABSENT;
        if slot < self.heap.len() {
            let moved = self.heap[slot].1 as usize;
            self.pos[moved] = slot as u32;
            self.sift_down(slot);
            self.sift_up(slot);
        }
    }

    /// Empties the heap in O(queued vertices).
    pub fn clear(&mut self) {
        for &(_, v) in &self.heap {
            self.pos[v as usize] = ABSENT;
        }
        self.heap.clear();
    }

    fn sift_up(&mut self, mut slot: usize) {
        while slot > 0 {
            let parent = (slot - 1) / 2;
            if !key_less(self.heap[slot].0, self.heap[parent].0) {
                break;
            }
            self.swap(slot, parent);
            slot = parent;
        }
    }

    fn sift_down(&mut self, mut slot: usize) {
        let n = self.heap.len();
        loop {
            let l = 2 * slot + 1;
            if l >= n {
                break;
            }
            let r = l + 1;
            let child = if r < n && key_less(self.heap[r].0, self.heap[l].0) {
                r
            } else {
                l
            };
            if !key_less(self.heap[child].0, self.heap[slot].0) {
                break;
            }
            self.swap(slot, child);
            slot = child;
        }
    }

    fn swap(&mut self, a: usize, b: usize) {
        self.heap.swap(a, b);
        self.pos[self.heap[a].1 as usize] = a as u32;
        self.pos[self.heap[b].1 as usize] = b as u32;
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn behaves_like_a_sorted_list(ops in proptest::collection::vec((0usize..40, 0u8..4, 0u64..10, 0u64..3), 0..200)) {
            let mut heap = IndexedHeap::new(40);
            let mut model: Vec<Option<Key>> = vec![None; 40];
            for (v, op, a, b) in ops {
                let key = [a, b];
                match op {
                    0 | 1 => { heap.push_or_update(v, key); model[v] = Some(key); }
                    2 => { heap.remove(v); model[v] = None; }
                    _ => {
                        let want = model.iter().flatten().copied().fold(None, |acc: Option<Key>, k| match acc {
                            Some(a) if !key_less(k, a) => Some(a),
                            _ => Some(k),
                        });
                        match heap.pop() {
                            None => prop_assert!(want.is_none()),
                            Some((u, k)) => {
                                prop_assert_eq!(Some(k), want);
                                prop_assert_eq!(model[u], Some(k));
                                model[u] = None;
                            }
                        }
                    }
                }
                prop_assert_eq!(heap.len(), model.iter().flatten().count());
                for (u, m) in model.iter().enumerate() {
                    prop_assert_eq!(heap.contains(u), m.is_some());
                }
            }
            heap.clear();
            prop_assert_eq!(heap.len(), 0);
            prop_assert_eq!(heap.top_key(), [u64::MAX; 2]);
        }
    }
}
