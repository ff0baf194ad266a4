//! From grid cells to the world path, and from the path to the local planner's goal.

use super::astar::Search;
use super::grid::{CostGrid, LETHAL, NEAR};

/// Slack when comparing a shortcut's cost with the grid path's [cells, weighted]: f32 sums of a
/// few hundred steps.
const COST_SLACK: f32 = 1e-3;

/// Writes the world path for the grid path `cells` into `out`, one point per cell, start to goal.
///
/// String pulling: from each kept cell the path runs straight to the farthest following cell for
/// which the straight segment crosses no cell near an obstacle (so the whole segment stays outside
/// the robot radius) and costs no more than the grid path it replaces (so it does not cut closer
/// to walls than the search chose to). Each straight piece is then resampled with as many evenly
/// spaced points as cells it replaced, so the path stays dense (points at most one diagonal cell
/// apart) for [`local_goal`], and fits the buffer sized for the grid path.
pub(crate) fn smooth_into(grid: &CostGrid, search: &Search, cells: &[u32], out: &mut Vec<(f64, f64)>) {
    out.clear();
    let Some(&last_cell) = cells.last() else {
        return;
    };
    let mut anchor = 0;
    while anchor + 1 < cells.len() {
        let mut end = anchor + 1;
        while end + 1 < cells.len() && shortcut_ok(grid, search, cells[anchor], cells[end + 1]) {
            end += 1;
        }
        let a = grid.center(cells[anchor] as usize);
        let b = grid.center(cells[end] as usize);
        let n = (end - anchor) as f64;
        for k in 0..end - anchor {
            let t = k as f64 / n;
            out.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
        }
        anchor = end;
    }
    out.push(grid.center(last_cell as usize));
}

/// True if the straight segment between the centres of cells `a` and `b` (a before b on the path)
/// avoids every near-obstacle cell and costs no more than the grid path between them.
fn shortcut_ok(grid: &CostGrid, search: &Search, a: u32, b: u32) -> bool {
    let (a, b) = (a as usize, b as usize);
    let budget = search.g(b) - search.g(a) + COST_SLACK;
    let (ax, ay) = grid.coords(a);
    let (bx, by) = grid.coords(b);
    let (ax, ay, bx, by) = (ax as i64, ay as i64, bx as i64, by as i64);
    let (nx, ny) = ((bx - ax).abs(), (by - ay).abs());
    let (sx, sy) = ((bx - ax).signum(), (by - ay).signum());
    let length = ((nx * nx + ny * ny) as f32).sqrt();
    let w = grid.width() as i64;
    let safe = |x: i64, y: i64| {
        let i = (y * w + x) as usize;
        grid.flags(i) & NEAR == 0 && grid.level(i) < LETHAL
    };
    // Walk the cells the segment crosses. Between centres, the k-th vertical cell boundary lies at
    // t = (2k + 1) / (2 nx); comparing the crossings in integers makes corner passes exact.
    let (mut x, mut y) = (ax, ay);
    let (mut kx, mut ky) = (0i64, 0i64);
    let (mut t_prev, mut cost) = (0f32, 0f32);
    loop {
        if !safe(x, y) {
            return false;
        }
        let tx = if kx < nx { Some((2 * kx + 1, 2 * nx)) } else { None };
        let ty = if ky < ny { Some((2 * ky + 1, 2 * ny)) } else { None };
        let (t_next, step_x, step_y) = match (tx, ty) {
            (None, None) => (1.0, false, false),
            (Some((p, q)), None) => (p as f32 / q as f32, true, false),
            (None, Some((p, q))) => (p as f32 / q as f32, false, true),
            (Some((px, qx)), Some((py, qy))) => match (px * qy).cmp(&(py * qx)) {
                std::cmp::Ordering::Less => (px as f32 / qx as f32, true, false),
                std::cmp::Ordering::Greater => (py as f32 / qy as f32, false, true),
                std::cmp::Ordering::Equal => (px as f32 / qx as f32, true, true),
            },
        };
        cost += (t_next - t_prev) * length * grid.multiplier((y * w + x) as usize);
        if cost > budget {
            return false;
        }
        if !step_x && !step_y {
            return true;
        }
        if step_x && step_y && (!safe(x + sx, y) || !safe(x, y + sy)) {
            // Through a corner: the two cells touching it must be safe too.
            return false;
        }
        if step_x {
            x += sx;
            kx += 1;
        }
        if step_y {
            y += sy;
            ky += 1;
        }
        t_prev = t_next;
    }
}

/// The local goal on a global path, as in the Potential Gap paper: the farthest path pose within
/// range that stays clear.
///
/// Walks forward from the path point nearest `robot` while points lie within `lookahead` metres of
/// the robot and `is_clear` (the local planner's egocircle test) holds, and returns the last such
/// point. `None` if the path is empty, the robot position or lookahead is not finite, or already
/// the nearest point is out of range or not clear (the caller should replan). Expects a dense path
/// such as [`GlobalPlanner::plan`](super::GlobalPlanner::plan) returns.
pub fn local_goal(
    path: &[(f64, f64)],
    robot: (f64, f64),
    lookahead: f64,
    is_clear: impl Fn((f64, f64)) -> bool,
) -> Option<(f64, f64)> {
    if !(robot.0.is_finite() && robot.1.is_finite() && lookahead >= 0.0) {
        return None;
    }
    let dist2 = |p: &(f64, f64)| (p.0 - robot.0).powi(2) + (p.1 - robot.1).powi(2);
    // First of the nearest points: a path passing near the robot twice continues from its earlier
    // pass. NaN points never compare nearer.
    let mut nearest = None;
    let mut best = f64::INFINITY;
    for (i, p) in path.iter().enumerate() {
        let d = dist2(p);
        if d < best {
            best = d;
            nearest = Some(i);
        }
    }
    let reach2 = lookahead * lookahead;
    let mut goal = None;
    for &p in &path[nearest?..] {
        if !(dist2(&p) <= reach2 && is_clear(p)) {
            break;
        }
        goal = Some(p);
    }
    goal
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn line(n: usize, step: f64) -> Vec<(f64, f64)> {
        (0..n).map(|i| (i as f64 * step, 0.0)).collect()
    }

    #[test]
    fn local_goal_is_the_farthest_point_in_range() {
        let path = line(101, 0.1);
        assert_eq!(local_goal(&path, (0.0, 0.0), 2.05, |_| true), Some(path[20]));
        // Starts from the nearest point, even behind the robot's previous progress.
        assert_eq!(local_goal(&path, (5.0, 0.3), 1.0, |_| true), Some(path[59]));
        // The last point of a short path.
        assert_eq!(local_goal(&path, (9.5, 0.0), 5.0, |_| true), Some(path[100]));
    }

    #[test]
    fn local_goal_stops_before_the_first_blocked_point() {
        let path = line(101, 0.1);
        let clear = |p: (f64, f64)| p.0 < 1.0 || p.0 > 1.5;
        assert_eq!(local_goal(&path, (0.0, 0.0), 3.0, clear), Some(path[9]), "never jumps past a blocked point");
        assert_eq!(local_goal(&path, (0.0, 0.0), 3.0, |_| false), None);
    }

    #[test]
    fn local_goal_refuses_bad_input() {
        let path = line(10, 0.1);
        assert_eq!(local_goal(&[], (0.0, 0.0), 3.0, |_| true), None);
        assert_eq!(local_goal(&path, (f64::NAN, 0.0), 3.0, |_| true), None);
        assert_eq!(local_goal(&path, (0.0, 0.0), f64::NAN, |_| true), None);
        assert_eq!(local_goal(&path, (0.0, 5.0), 3.0, |_| true), None, "path out of range");
        assert_eq!(local_goal(&[(f64::NAN, 0.0)], (0.0, 0.0), 3.0, |_| true), None);
    }

    proptest! {
        #[test]
        fn local_goal_is_in_range_clear_and_on_the_path(
            pts in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 0..50),
            robot in (-10.0f64..10.0, -10.0f64..10.0),
            lookahead in 0.0f64..8.0,
            blocked_x in -10.0f64..10.0,
        ) {
            let clear = |p: (f64, f64)| p.0 < blocked_x;
            if let Some(g) = local_goal(&pts, robot, lookahead, clear) {
                prop_assert!(pts.contains(&g));
                prop_assert!(clear(g));
                prop_assert!((g.0 - robot.0).hypot(g.1 - robot.1) <= lookahead + 1e-9);
            }
        }
    }
}
