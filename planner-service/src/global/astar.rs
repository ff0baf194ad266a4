//! A* over the cost grid with buffers sized once for the whole grid.
//!
//! Per-cell state is valid only when the cell's stamp equals the current search generation, so a
//! new search never clears the arrays. The open list is a 4-ary heap indexed by cell (decrease-key
//! in place; half the levels of a binary heap, and a node's four children lie side by side in
//! memory), so it never holds more entries than there are cells. Heap order is (f, h, cell): on
//! equal f the cell nearer the goal goes first (fewer expansions on open floors), and the cell
//! index settles exact ties, so the same inputs always give the same path.

use super::GlobalError;
use super::grid::{CostGrid, empty_vec, filled_vec};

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

/// Open-list entry; the derived order compares f, then h, then the cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Entry {
    /// f = g + h above h, each as the bits of a non-negative f32 (which order like the values):
    /// one comparison orders by f, then h.
    fh: u64,
    cell: u32,
}

impl Entry {
    fn new(f: f32, h: f32, cell: usize) -> Self {
        Self { fh: (u64::from(f.to_bits()) << 32) | u64::from(h.to_bits()), cell: cell as u32 }
    }
}

/// A* state for one grid.
pub(crate) struct Search {
    /// Cost from the start [cells, weighted].
    g: Vec<f32>,
    stamp: Vec<u32>,
    /// Index in `heap`, or [`CLOSED`].
    heap_pos: Vec<u32>,
    /// Index into [`STEPS`] of the step that reached the cell.
    parent_step: Vec<u8>,
    heap: Vec<Entry>,
    generation: u32,
    expanded: u32,
}

impl Search {
    pub fn new(cells: usize) -> Result<Self, GlobalError> {
        Ok(Self {
            g: filled_vec(cells, 0.0)?,
            stamp: filled_vec(cells, 0)?,
            heap_pos: filled_vec(cells, 0)?,
            parent_step: filled_vec(cells, NO_PARENT)?,
            heap: empty_vec(cells)?,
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
            self.stamp.fill(0);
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

        self.stamp[start] = generation;
        self.g[start] = 0.0;
        self.parent_step[start] = NO_PARENT;
        let (sx, sy) = grid.coords(start);
        self.push(Entry::new(0.0, heuristic(sx as i64, sy as i64), start));

        while let Some(entry) = self.pop() {
            let cur = entry.cell as usize;
            self.heap_pos[cur] = CLOSED;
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
                let fresh = self.stamp[next] != generation;
                if !fresh && self.heap_pos[next] == CLOSED {
                    continue;
                }
                let g_new = g_cur + len * grid.multiplier(next);
                if !fresh && g_new >= self.g[next] {
                    continue;
                }
                self.stamp[next] = generation;
                self.g[next] = g_new;
                self.parent_step[next] = step as u8;
                let hn = heuristic(nx, ny);
                let e = Entry::new(g_new + hn, hn, next);
                if fresh {
                    self.push(e);
                } else {
                    let pos = self.heap_pos[next] as usize;
                    self.heap[pos] = e;
                    self.sift_up(pos);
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
        let pos = self.heap.len();
        self.heap.push(e);
        self.heap_pos[e.cell as usize] = pos as u32;
        self.sift_up(pos);
    }

    fn pop(&mut self) -> Option<Entry> {
        let last = self.heap.pop()?;
        if self.heap.is_empty() {
            return Some(last);
        }
        let top = std::mem::replace(&mut self.heap[0], last);
        self.heap_pos[last.cell as usize] = 0;
        self.sift_down(0);
        Some(top)
    }

    fn sift_up(&mut self, mut pos: usize) {
        let e = self.heap[pos];
        while pos > 0 {
            let parent = (pos - 1) / ARITY;
            let p = self.heap[parent];
            if p <= e {
                break;
            }
            self.heap[pos] = p;
            self.heap_pos[p.cell as usize] = pos as u32;
            pos = parent;
        }
        self.heap[pos] = e;
        self.heap_pos[e.cell as usize] = pos as u32;
    }

    fn sift_down(&mut self, mut pos: usize) {
        let n = self.heap.len();
        let e = self.heap[pos];
        loop {
            let first = ARITY * pos + 1;
            if first >= n {
                break;
            }
            let mut child = first;
            for k in first + 1..(first + ARITY).min(n) {
                if self.heap[k] < self.heap[child] {
                    child = k;
                }
            }
            let c = self.heap[child];
            if c >= e {
                break;
            }
            self.heap[pos] = c;
            self.heap_pos[c.cell as usize] = pos as u32;
            pos = child;
        }
        self.heap[pos] = e;
        self.heap_pos[e.cell as usize] = pos as u32;
    }
}
