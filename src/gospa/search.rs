//! The Dijkstra search of a shortest augmenting path on reduced costs, shared
//! by the component solver ([`super::component`]) and the large-component
//! one ([`super::large`]): the reached columns in a list scanned for the
//! nearest (a binary heap with lazy deletion once there are many), and
//! per-column distance, predecessor and state reset through the columns it
//! touched (so one search costs what it reaches, not the whole graph). Both
//! settle the nearest column first, the smallest index of equals.

use std::collections::BinaryHeap;

/// Marks a column or row without a partner, or a path's start.
pub(super) const NONE: usize = usize::MAX;

/// A column's distance in the heap: ordered by distance, then by column (a
/// deterministic total order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Reach(f64, usize);

impl Eq for Reach {}

impl PartialOrd for Reach {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Reach {
    /// Reversed, so that the max-heap `BinaryHeap` pops the nearest column first.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

const UNTOUCHED: u8 = 0;
const REACHED: u8 = 1;
const SETTLED: u8 = 2;

/// Reached columns kept in a list (scanned for the nearest) up to this many;
/// beyond it the search moves them into a binary heap.
const LIST_LIMIT: usize = 256;

/// The buffers of one search, reused across searches.
#[derive(Debug, Clone, Default)]
pub(super) struct Search {
    pub(super) dist: Vec<f64>,
    /// The column the shortest path came from (`NONE`: the free row itself).
    pub(super) way: Vec<usize>,
    state: Vec<u8>,
    touched: Vec<usize>,
    /// The columns settled before the free one, in order.
    pub(super) settled: Vec<usize>,
    /// Reached, unsettled columns with their distances, and each one's
    /// place in it (while the search is small).
    todo: Vec<(f64, usize)>,
    place: Vec<usize>,
    /// The same in a heap with lazy deletion (once the search is large).
    heap: BinaryHeap<Reach>,
    in_heap: bool,
    /// Columns settled over all searches since the last [`Search::reset`]:
    /// a deterministic work count.
    pub(super) pops: u64,
}

impl Search {
    /// Sizes the buffers for `columns` columns, all untouched.
    pub(super) fn reset(&mut self, columns: usize) {
        self.dist.clear();
        self.dist.resize(columns, f64::INFINITY);
        self.way.clear();
        self.way.resize(columns, NONE);
        self.state.clear();
        self.state.resize(columns, UNTOUCHED);
        self.place.clear();
        self.place.resize(columns, NONE);
        self.touched.clear();
        self.settled.clear();
        self.todo.clear();
        self.heap.clear();
        self.in_heap = false;
        self.pops = 0;
    }

    /// Starts a search (after the previous one's [`Search::finish`]).
    pub(super) fn begin(&mut self) {
        self.heap.clear();
        self.todo.clear();
        self.in_heap = false;
        self.touched.clear();
        self.settled.clear();
    }

    /// Column `s` reached at reduced distance `d` from column `from`.
    #[inline]
    pub(super) fn reach(&mut self, s: usize, d: f64, from: usize) {
        if self.state[s] == UNTOUCHED {
            self.state[s] = REACHED;
            self.touched.push(s);
            if !self.in_heap {
                self.place[s] = self.todo.len();
                self.todo.push((f64::INFINITY, s));
            }
        }
        if d < self.dist[s] {
            self.dist[s] = d;
            self.way[s] = from;
            if self.in_heap {
                self.heap.push(Reach(d, s));
            } else {
                self.todo[self.place[s]].0 = d;
                if self.todo.len() > LIST_LIMIT {
                    self.move_to_heap();
                }
            }
        }
    }

    fn move_to_heap(&mut self) {
        self.in_heap = true;
        self.heap
            .extend(self.todo.drain(..).map(|(d, s)| Reach(d, s)));
    }

    pub(super) fn is_settled(&self, s: usize) -> bool {
        self.state[s] == SETTLED
    }

    /// The nearest column not settled yet (the smallest of equals), now
    /// settled: (distance, column). The list and the heap settle the same
    /// columns in the same order.
    pub(super) fn settle_next(&mut self) -> Option<(f64, usize)> {
        let s = if self.in_heap {
            self.pop_heap()?
        } else {
            self.pop_list()?
        };
        self.state[s] = SETTLED;
        self.pops += 1;
        Some((self.dist[s], s))
    }

    fn pop_list(&mut self) -> Option<usize> {
        let mut best = *self.todo.first()?;
        let mut at = 0;
        for (k, &(d, s)) in self.todo.iter().enumerate().skip(1) {
            if d < best.0 || (d == best.0 && s < best.1) {
                best = (d, s);
                at = k;
            }
        }
        self.todo.swap_remove(at);
        if let Some(&(_, moved)) = self.todo.get(at) {
            self.place[moved] = at;
        }
        Some(best.1)
    }

    fn pop_heap(&mut self) -> Option<usize> {
        while let Some(Reach(d, s)) = self.heap.pop() {
            if self.state[s] == SETTLED || d > self.dist[s] {
                continue;
            }
            return Some(s);
        }
        None
    }

    /// Resets every column this search touched.
    pub(super) fn finish(&mut self) {
        for &s in &self.touched {
            self.state[s] = UNTOUCHED;
            self.dist[s] = f64::INFINITY;
            self.way[s] = NONE;
        }
    }
}
