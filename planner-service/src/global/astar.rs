//! A* over the cost grid with buffers sized once for the whole grid.
//!
//! Per-cell state is valid only when the cell's stamp equals the current search generation, so a
//! new search never clears the arrays. The open list is a 4-ary heap indexed by cell (decrease-key
//! in place; half the levels of a binary heap), so it never holds more entries than there are
//! cells. Heap order is (f, h, cell): on equal f the cell nearer the goal goes first (fewer
//! expansions on open floors), and the cell index settles exact ties, so the same inputs always
//! give the same path. That order is total (no two entries share a cell), so the sequence of
//! expanded cells depends on it alone, not on how the heap arranges its entries.

use super::GlobalError;
use super::grid::{CostGrid, filled_vec};

/// Heap position of a cell that was expanded.
const CLOSED: u32 = u32::MAX;
/// Parent direction of the start cell.
const NO_PARENT: u8 = u8::MAX;

const SQRT_2: f32 = std::f32::consts::SQRT_2;
/// The 8 neighbour steps: (dx, dy, length in cells). Orthogonal first: ties prefer them.
pub(crate) const STEPS: [(i32, i32, f32); 8] = [
    (1, 0, 1.0),
    (0, 1, 1.0),
    (-1, 0, 1.0),
    (0, -1, 1.0),
    (1, 1, SQRT_2),
    (-1, 1, SQRT_2),
    (-1, -1, SQRT_2),
    (1, -1, SQRT_2),
];

/// Children per node of the open list's heap.
const ARITY: usize = 4;

/// Open-list entry as one integer whose order is the heap's: f = g + h, then h, each as the bits
/// of a non-negative f32 (which order like the values), then the cell.
type Entry = u128;

fn entry(f: f32, h: f32, cell: usize) -> Entry {
    (u128::from(f.to_bits()) << 64) | (u128::from(h.to_bits()) << 32) | cell as u128
}

fn entry_cell(e: Entry) -> usize {
    e as u32 as usize
}

/// The heap's empty slots hold this: above every entry, so a node's children are compared as
/// four without checking which exist.
const VACANT: Entry = u128::MAX;

/// The four children of one heap node, on one cache line.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Siblings([Entry; ARITY]);

/// The open list: a 4-ary min-heap of [`Entry`] in which node `i`'s children are `ARITY * i + 1`
/// to `ARITY * i + ARITY`. Slot `i` is stored at `i + ARITY - 1`, so every node's children share
/// one [`Siblings`], and every slot from `len` on is [`VACANT`].
struct OpenList {
    slots: Vec<Siblings>,
    len: usize,
}

impl OpenList {
    fn new(cells: usize) -> Result<Self, GlobalError> {
        // Room for `cells` entries from slot ARITY - 1 on, plus the children (all vacant) of the
        // last nodes.
        let groups = (cells + ARITY - 1).div_ceil(ARITY) + 1;
        Ok(Self { slots: filled_vec(groups, Siblings([VACANT; ARITY]))?, len: 0 })
    }

    #[inline]
    fn get(&self, i: usize) -> Entry {
        let p = i + ARITY - 1;
        self.slots[p / ARITY].0[p % ARITY]
    }

    #[inline]
    fn set(&mut self, i: usize, e: Entry) {
        let p = i + ARITY - 1;
        self.slots[p / ARITY].0[p % ARITY] = e;
    }

    /// Index and entry of the least child of node `i` (vacant if it has none).
    #[inline]
    fn least_child(&self, i: usize) -> (usize, Entry) {
        // Children ARITY * i + 1 ..= ARITY * i + ARITY are the stored group i + 1.
        let [a, b, c, d] = self.slots[i + 1].0;
        // Selects without branches: which child is least is what a branch would mispredict.
        let (ab, iab) = if b < a { (b, 1) } else { (a, 0) };
        let (cd, icd) = if d < c { (d, 3) } else { (c, 2) };
        let (m, k) = if cd < ab { (cd, icd) } else { (ab, iab) };
        (ARITY * i + 1 + k, m)
    }

    fn clear(&mut self) {
        for i in 0..self.len {
            self.set(i, VACANT);
        }
        self.len = 0;
    }
}

#[derive(Clone, Copy)]
#[repr(C)]
struct CellState {
    stamp: u32,
    heap_pos: u32,
}

/// A* state for one grid.
pub(crate) struct Search {
    /// Cost from the start [cells, weighted].
    g: Vec<f32>,
    /// Per cell: the generation of its state, and its index in `heap` or [`CLOSED`]; side by
    /// side, as a neighbour's test reads both.
    cell: Vec<CellState>,
    /// Index into [`STEPS`] of the step that reached the cell.
    parent_step: Vec<u8>,
    heap: OpenList,
    generation: u32,
    expanded: u32,
}

impl Search {
    pub fn new(cells: usize) -> Result<Self, GlobalError> {
        Ok(Self {
            g: filled_vec(cells, 0.0)?,
            cell: filled_vec(cells, CellState { stamp: 0, heap_pos: 0 })?,
            parent_step: filled_vec(cells, NO_PARENT)?,
            heap: OpenList::new(cells)?,
            generation: 0,
            expanded: 0,
        })
    }

    /// Cells expanded by the last search.
    pub fn expanded(&self) -> u32 {
        self.expanded
    }

    /// Cost from the start of a cell reached by the last search.
    pub fn g(&self, cell: usize) -> f32 {
        self.g[cell]
    }

    /// Searches from `start` to `goal` (cell indices). Lethal cells are entered only from lethal
    /// cells, so a start inside lethal space may leave it but no path ever goes back in; obstacle
    /// cells are never entered, and diagonal steps never cut the corner of a cell they could not
    /// enter. Returns whether the goal was reached.
    pub fn run(&mut self, grid: &CostGrid, start: usize, goal: usize) -> bool {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            // Once every 2^32 searches: old stamps could alias the new generation.
            self.cell.fill(CellState { stamp: 0, heap_pos: 0 });
            self.generation = 1;
        }
        let generation = self.generation;
        self.heap.clear();
        self.expanded = 0;
        let w = grid.width() as i64;
        let (gx, gy) = grid.coords(goal);
        let heuristic = |x: i64, y: i64| {
            let dx = (x - gx as i64).unsigned_abs() as f32;
            let dy = (y - gy as i64).unsigned_abs() as f32;
            // Octile distance: exact on an empty grid, and every step factor is at least 1.
            dx.max(dy) + (SQRT_2 - 1.0) * dx.min(dy)
        };

        self.cell[start].stamp = generation;
        self.g[start] = 0.0;
        self.parent_step[start] = NO_PARENT;
        let (sx, sy) = grid.coords(start);
        self.push(entry(0.0, heuristic(sx as i64, sy as i64), start));

        while let Some(top) = self.pop() {
            let cur = entry_cell(top);
            self.cell[cur].heap_pos = CLOSED;
            self.expanded += 1;
            if cur == goal {
                return true;
            }
            let (cx, cy) = grid.coords(cur);
            let (cx, cy) = (cx as i64, cy as i64);
            let g_cur = self.g[cur];
            // The steps the grid allows out of this cell (bounds, obstacles, lethal space and
            // corners; only a start in lethal space is ever expanded from one), in STEPS order.
            let mut moves = grid.moves(cur);
            while moves != 0 {
                let step = moves.trailing_zeros() as usize;
                moves &= moves - 1;
                let (dx, dy, len) = STEPS[step];
                let (nx, ny) = (cx + dx as i64, cy + dy as i64);
                let next = (ny * w + nx) as usize;
                let fresh = self.cell[next].stamp != generation;
                if !fresh && self.cell[next].heap_pos == CLOSED {
                    continue;
                }
                let g_new = g_cur + len * grid.multiplier(next);
                if !fresh && g_new >= self.g[next] {
                    continue;
                }
                self.cell[next].stamp = generation;
                self.g[next] = g_new;
                self.parent_step[next] = step as u8;
                let hn = heuristic(nx, ny);
                let e = entry(g_new + hn, hn, next);
                if fresh {
                    self.push(e);
                } else {
                    let pos = self.cell[next].heap_pos as usize;
                    self.sift_up(pos, e);
                }
            }
        }
        false
    }

    /// Writes the cells of the path found by [`run`](Self::run), start to goal, into `out`
    /// (whose capacity must be at least the number of grid cells).
    pub fn extract(&self, grid: &CostGrid, start: usize, goal: usize, out: &mut Vec<u32>) {
        out.clear();
        let w = grid.width() as i64;
        let mut cur = goal;
        // A path visits each cell at most once; the bound only guards against a broken chain.
        while out.len() < out.capacity() {
            out.push(cur as u32);
            if cur == start {
                break;
            }
            let Some(&(dx, dy, _)) = STEPS.get(self.parent_step[cur] as usize) else {
                break;
            };
            cur = (cur as i64 - dy as i64 * w - dx as i64) as usize;
        }
        out.reverse();
    }

    fn push(&mut self, e: Entry) {
        // Capacity is the number of cells and each cell is in the heap at most once.
        let pos = self.heap.len;
        self.heap.len += 1;
        self.sift_up(pos, e);
    }

    /// Removes the least entry. The hole it leaves at the root is passed down along the least
    /// children to the bottom, and the last entry goes in there and up: it mostly belongs near
    /// the bottom, so this spares comparing it on every level on the way down.
    fn pop(&mut self) -> Option<Entry> {
        let heap = &mut self.heap;
        if heap.len == 0 {
            return None;
        }
        let top = heap.get(0);
        heap.len -= 1;
        let last = heap.get(heap.len);
        heap.set(heap.len, VACANT);
        if heap.len == 0 {
            return Some(top);
        }
        let mut hole = 0;
        while ARITY * hole + 1 < heap.len {
            let (child, c) = heap.least_child(hole);
            heap.set(hole, c);
            self.cell[entry_cell(c)].heap_pos = hole as u32;
            hole = child;
        }
        self.sift_up(hole, last);
        Some(top)
    }

    /// Puts `e` at `pos` (a hole, or `e`'s own slot with a larger entry) and moves it up.
    fn sift_up(&mut self, mut pos: usize, e: Entry) {
        while pos > 0 {
            let parent = (pos - 1) / ARITY;
            let p = self.heap.get(parent);
            if p <= e {
                break;
            }
            self.heap.set(pos, p);
            self.cell[entry_cell(p)].heap_pos = pos as u32;
            pos = parent;
        }
        self.heap.set(pos, e);
        self.cell[entry_cell(e)].heap_pos = pos as u32;
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use proptest::prelude::*;

    use super::*;

    const CELLS: usize = 40;

    proptest! {
        /// Through any mix of pushes, decrease-keys and pops the open list pops what an ordered
        /// set of the same entries would, and every cell's recorded position holds its entry.
        #[test]
        fn the_open_list_pops_in_entry_order(
            ops in prop::collection::vec((0..CELLS, 0u32..300, 0u32..30, 0u8..3), 1..600),
        ) {
            let mut search = Search::new(CELLS).unwrap();
            let mut reference = BTreeSet::new();
            let mut queued: [Option<Entry>; CELLS] = [None; CELLS];
            for (cell, f, h, op) in ops {
                if op == 0 {
                    let popped = search.pop();
                    prop_assert_eq!(popped, reference.pop_first());
                    if let Some(e) = popped {
                        queued[entry_cell(e)] = None;
                    }
                } else {
                    let e = entry(f as f32, h as f32, cell);
                    match queued[cell] {
                        None => search.push(e),
                        Some(old) if e < old => {
                            reference.remove(&old);
                            search.sift_up(search.cell[cell].heap_pos as usize, e);
                        }
                        Some(_) => continue,
                    }
                    reference.insert(e);
                    queued[cell] = Some(e);
                }
                prop_assert_eq!(search.heap.len, reference.len());
                for e in &reference {
                    prop_assert_eq!(search.heap.get(search.cell[entry_cell(*e)].heap_pos as usize), *e);
                }
            }
            while let Some(e) = reference.pop_first() {
                prop_assert_eq!(search.pop(), Some(e));
            }
            prop_assert_eq!(search.pop(), None);
        }
    }

    #[test]
    fn entries_order_by_f_then_h_then_cell() {
        assert!(entry(1.0, 5.0, 9) < entry(2.0, 0.0, 0));
        assert!(entry(1.0, 0.5, 9) < entry(1.0, 1.0, 0));
        assert!(entry(1.0, 1.0, 3) < entry(1.0, 1.0, 4));
        assert!(entry(f32::MAX, f32::MAX, u32::MAX as usize) < VACANT);
    }
}
