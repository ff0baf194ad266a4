//! Gap detection in perception space and swept gap prioritisation (paper section II-A).
//!
//! Convention (as the reference): bins grow counter-clockwise; a gap runs from its `l` endpoint
//! (lower index, clockwise side) to its `r` endpoint (higher index), possibly across the +-pi
//! seam, so `r` may be numerically smaller than `l`. A "left-type" gap has its near side at `l`.

use core::f64::consts::PI;

use crate::fixed::FixedVec;
use crate::perception::Egocircle;

/// A gap between two egocircle bins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// Lower-index endpoint bin.
    pub l: usize,
    /// Higher-index endpoint bin (counter-clockwise from `l`).
    pub r: usize,
    /// Range at `l` \[m\].
    pub l_range: f64,
    /// Range at `r` \[m\].
    pub r_range: f64,
    /// Radial (sideways to the robot) rather than swept (facing it).
    pub radial: bool,
}

impl Gap {
    /// Bins from `l` to `r`, counter-clockwise (1..N).
    #[inline]
    pub fn extent(&self, n: usize) -> usize {
        let e = (self.r + n - self.l) % n;
        if e == 0 { n } else { e }
    }

    /// Angular extent \[rad\].
    #[inline]
    pub fn angle(&self, n: usize) -> f64 {
        self.extent(n) as f64 * 2.0 * PI / n as f64
    }

    /// Near side at `l`.
    #[inline]
    pub fn left_type(&self) -> bool {
        self.l_range < self.r_range
    }

    /// Distance between the endpoints (law of cosines) \[m\].
    pub fn chord(&self, n: usize) -> f64 {
        chord(self.l_range, self.r_range, self.angle(n))
    }
}

/// Length of the segment between two points at ranges `a`, `b` separated by angle `t`.
#[inline]
pub fn chord(a: f64, b: f64, t: f64) -> f64 {
    (a * a + b * b - 2.0 * a * b * t.cos()).max(0.0).sqrt()
}

/// The paper's radial/swept test: with `t` the angular extent, the angle at the near endpoint
/// of the triangle (robot, endpoints) exceeds `tau_alpha` for a radial gap.
pub fn is_radial(l_range: f64, r_range: f64, t: f64, tau_alpha: f64) -> bool {
    if t >= PI {
        return false;
    }
    let c = chord(l_range, r_range, t);
    if c <= 1e-12 {
        return false;
    }
    let s = l_range.min(r_range);
    let far_angle = (s * t.sin() / c).clamp(-1.0, 1.0).asin();
    PI - t - far_angle > tau_alpha
}

/// Finds raw gaps (paper: first pass) into `out`: swept candidates are runs of empty bins,
/// spanning from the last occupied bin before the run to the first after; radial candidates are
/// range jumps larger than `2 r_ins` between neighbouring occupied bins. Only gaps whose chord
/// exceeds `2 r_ins` are kept. Returns false if every bin is empty (open space: no endpoints).
pub fn detect(ego: &Egocircle, r_ins: f64, tau_alpha: f64, out: &mut FixedVec<Gap>) -> bool {
    out.clear();
    let n = ego.bins();
    let Some(start) = (0..n).find(|&i| !ego.is_empty_bin(i as isize)) else {
        return false;
    };
    let width = 2.0 * r_ins;
    let ranges = ego.ranges();
    let mut run_from: Option<usize> = None;
    // Once round from `start`, each bin `i` with its predecessor `p` (no division per bin).
    let mut i = start;
    let mut free_i = false;
    for _ in 0..n {
        let (p, free_p) = (i, free_i);
        i = if i + 1 == n { 0 } else { i + 1 };
        free_i = ego.is_empty_bin(i as isize);
        let candidate = match (free_p, free_i) {
            (false, true) => {
                run_from = Some(p);
                None
            }
            (true, false) => run_from.take().map(|l| (l, i, false)),
            (false, false) if (ranges[i] - ranges[p]).abs() > width => Some((p, i, true)),
            _ => None,
        };
        if let Some((l, r, jump)) = candidate {
            let mut g = Gap { l, r, l_range: ego.range(l as isize), r_range: ego.range(r as isize), radial: jump };
            // The chord measures the opening only the short way round: a free run of pi or more
            // (all of space around a lone obstacle, say) is open whatever its endpoints' distance.
            if g.angle(n) < PI && g.chord(n) <= width {
                continue;
            }
            if !jump {
                g.radial = is_radial(g.l_range, g.r_range, g.angle(n), tau_alpha);
            }
            if out.push(g).is_err() {
                break;
            }
        }
    }
    true
}

/// Smallest range strictly between bins `l` and `r` (counter-clockwise); +inf if adjacent.
fn min_range_between(ego: &Egocircle, l: usize, r: usize) -> f64 {
    let n = ego.bins();
    let span = (r + n - l) % n;
    if span <= 1 {
        return f64::INFINITY;
    }
    // The bins l+1 .. l+span-1, wrapped: at most two runs.
    let ranges = ego.ranges();
    let (first, wrapped) = if l + span <= n {
        (&ranges[l + 1..l + span], &ranges[..0])
    } else {
        (&ranges[l + 1..], &ranges[..l + span - n])
    };
    first.iter().chain(wrapped).copied().fold(f64::INFINITY, f64::min)
}

/// Swept gap prioritisation (paper: second pass): merges radial gaps with the gaps around them
/// into swept gaps where no obstacle lies in between, in one pass with a stack.
///
/// - A radial right-type gap G looks back for the earliest stacked gap J that is left-type or
///   swept, lies within `merge_bins` of G, and such that both outer endpoints are at least
///   `2 r_ins` closer than every bin between them; J then extends to G's far side and the gaps
///   stacked after J are dropped.
/// - A swept gap merges into a radial left-type stack top whose facing range differs by less
///   than `merge_distance`, under the same span and clearance conditions (the paper: "a gap is
///   mergable with an incoming gap if there are no closer obstacle points in between").
///
/// A merged gap counts as swept while merging continues; at the end every gap is re-classified
/// from its final endpoints. `out` receives the result.
pub fn simplify(
    ego: &Egocircle,
    raw: &[Gap],
    r_ins: f64,
    merge_bins: usize,
    merge_distance: f64,
    tau_alpha: f64,
    out: &mut FixedVec<Gap>,
) {
    out.clear();
    let n = ego.bins();
    let width = 2.0 * r_ins;
    for &g in raw {
        if g.radial && !g.left_type() {
            let mut target = None;
            for (j, h) in out.iter().enumerate() {
                if h.radial && !h.left_type() {
                    continue;
                }
                let span = (g.r + n - h.l) % n;
                if span >= merge_bins {
                    continue;
                }
                let between = min_range_between(ego, h.l, g.r) - width;
                if g.r_range <= between && h.l_range <= between {
                    target = Some(j);
                    break;
                }
            }
            if let Some(j) = target {
                out.truncate(j + 1);
                if let Some(h) = out.last_mut() {
                    h.r = g.r;
                    h.r_range = g.r_range;
                    h.radial = false;
                }
                continue;
            }
        } else if !g.radial
            && let Some(top) = out.last_mut()
        {
            // Like every merge, only across a bounded span, and with nothing in between
            // closer than the radial gap's near side.
            let span = (g.r + n - top.l) % n;
            let mergeable = top.radial
                && top.left_type()
                && (top.r_range - g.l_range).abs() < merge_distance
                && span < merge_bins
                && min_range_between(ego, top.l, g.r) >= top.l_range;
            if mergeable {
                top.r = g.r;
                top.r_range = g.r_range;
                // The merged gap is swept: it must not go on absorbing the next swept gap.
                top.radial = false;
                continue;
            }
        }
        if out.push(g).is_err() {
            break;
        }
    }
    for g in out.iter_mut() {
        g.radial = is_radial(g.l_range, g.r_range, g.angle(n), tau_alpha);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::Pose;
    use interfaces::msg::LaserScan;

    const R_INS: f64 = 0.2;
    const TAU_ALPHA: f64 = 3.0 * PI / 4.0;

    /// An egocircle from a 360-degree, 3840-beam scan whose range along bearing a is f(a).
    pub(crate) fn ego_from(bins: usize, f: impl Fn(f64) -> f32) -> Egocircle {
        let mut s = LaserScan {
            stamp_ns: 1,
            angle_min: -core::f32::consts::PI,
            angle_increment: core::f32::consts::TAU / 3840.0,
            range_min: 0.05,
            range_max: 5.0,
            beam_count: 3840,
            ..LaserScan::EMPTY
        };
        for i in 0..3840 {
            s.ranges[i] = f(s.angle_min as f64 + i as f64 * s.angle_increment as f64);
        }
        let mut e = Egocircle::new(bins, 3.0);
        e.update(&Pose::default(), Some(&s), 0.2);
        e
    }

    fn gaps_of(e: &Egocircle) -> Vec<Gap> {
        let mut raw = FixedVec::with_capacity(256);
        detect(e, R_INS, TAU_ALPHA, &mut raw);
        let mut out = FixedVec::with_capacity(256);
        simplify(e, &raw, R_INS, e.bins() / 4, 0.2, TAU_ALPHA, &mut out);
        out.to_vec()
    }

    fn bearing_of(e: &Egocircle, i: usize) -> f64 {
        e.angle(i as isize)
    }

    #[test]
    fn the_radial_test_matches_the_paper_geometry() {
        // Facing the robot: equal ranges, any width below pi is swept.
        assert!(!is_radial(2.0, 2.0, 0.5, TAU_ALPHA));
        // A tiny angle and a large range difference: the gap line points away from the robot.
        assert!(is_radial(1.0, 2.0, 0.05, TAU_ALPHA));
        // A wide angle between the same ranges faces the robot.
        assert!(!is_radial(1.0, 2.0, 1.2, TAU_ALPHA));
    }

    #[test]
    fn a_wall_with_one_opening_gives_one_swept_gap_through_the_opening() {
        // A wall 2 m ahead (x = 2) with a 1 m opening between y = -0.5 and 0.5; open behind.
        let e = ego_from(512, |a| {
            let c = a.cos();
            if c <= 0.05 {
                return f32::INFINITY;
            }
            let y = 2.0 * a.tan();
            if y.abs() < 0.5 || y.abs() > 3.0 { f32::INFINITY } else { (2.0 / c) as f32 }
        });
        let gaps = gaps_of(&e);
        let ahead: Vec<_> = gaps
            .iter()
            .filter(|g| {
                let m = bearing_of(&e, g.l) + g.angle(512) / 2.0;
                crate::geometry::wrap(m).abs() < 0.3
            })
            .collect();
        assert_eq!(ahead.len(), 1, "{gaps:?}");
        let g = ahead[0];
        assert!(!g.radial);
        // The endpoints are the opening's edges, 2.06 m away at about -+14 degrees.
        assert!((g.l_range - 2.06).abs() < 0.05 && (g.r_range - 2.06).abs() < 0.05, "{g:?}");
        assert!((bearing_of(&e, g.l) + 0.245).abs() < 0.02 && (bearing_of(&e, g.r) - 0.245).abs() < 0.02, "{g:?}");
        assert!((g.chord(512) - 1.0).abs() < 0.05);
    }

    #[test]
    fn a_corridor_gives_gaps_ahead_and_behind() {
        // Walls at y = +-0.6, infinitely long: the corridor is open ahead and behind.
        let e = ego_from(512, |a| {
            let s = a.sin().abs();
            if s < 1e-3 { f32::INFINITY } else { (0.6 / s) as f32 }
        });
        let gaps = gaps_of(&e);
        assert_eq!(gaps.len(), 2, "{gaps:?}");
        let mut centres: Vec<f64> =
            gaps.iter().map(|g| crate::geometry::wrap(bearing_of(&e, g.l) + g.angle(512) / 2.0)).collect();
        centres.sort_by(f64::total_cmp);
        // One gap straddles +-pi (behind), one is ahead; both swept and symmetric.
        assert!(centres[0].abs() > 3.0 || centres[1].abs() > 3.0, "{centres:?}");
        assert!(centres.iter().any(|c| c.abs() < 0.02), "{centres:?}");
        assert!(gaps.iter().all(|g| !g.radial && (g.l_range - g.r_range).abs() < 0.05));
    }

    #[test]
    fn a_gap_straddling_pi_is_one_gap_for_any_bin_count() {
        for bins in [16usize, 100, 511, 512, 777] {
            // Everything at 1.5 m except an opening of 60 degrees behind the robot.
            let e = ego_from(bins, |a| if a.abs() > PI - 0.52 { f32::INFINITY } else { 1.5 });
            let gaps = gaps_of(&e);
            assert_eq!(gaps.len(), 1, "bins {bins}: {gaps:?}");
            let g = gaps[0];
            assert!(g.r < g.l, "bins {bins}: the gap crosses the seam: {g:?}");
            let mid = crate::geometry::wrap(bearing_of(&e, g.l) + g.angle(bins) / 2.0);
            assert!(mid.abs() > PI - 0.1, "bins {bins}: centred behind: {mid}");
        }
    }

    #[test]
    fn a_radial_gap_beside_a_wall_is_detected_and_typed() {
        // A wall at x = 1 on the right (bearings -pi/2..-0.3) ending at bearing -0.3, and a
        // farther wall at 2.5 m beyond it: a range jump at the wall's end.
        let e = ego_from(512, |a| {
            if (-PI / 2.0..-0.3).contains(&a) {
                (1.0 / a.cos().max(1e-3)) as f32
            } else if (-0.3..0.6).contains(&a) {
                2.5
            } else {
                f32::INFINITY
            }
        });
        let mut raw = FixedVec::with_capacity(64);
        detect(&e, R_INS, TAU_ALPHA, &mut raw);
        let jump = raw.iter().find(|g| g.radial && (bearing_of(&e, g.r) + 0.3).abs() < 0.03);
        let g = jump.unwrap_or_else(|| panic!("no radial gap at the wall's end: {raw:?}"));
        assert!(g.left_type(), "near side (the wall's end) is the lower index: {g:?}");
        assert!((g.l_range - 1.046).abs() < 0.03 && (g.r_range - 2.5).abs() < 0.01, "{g:?}");
    }

    #[test]
    fn an_empty_scan_has_no_endpoints_and_a_blocked_scan_no_gaps() {
        let e = ego_from(512, |_| f32::INFINITY);
        let mut raw = FixedVec::with_capacity(64);
        assert!(!detect(&e, R_INS, TAU_ALPHA, &mut raw));
        assert!(raw.is_empty());
        let e = ego_from(512, |_| 0.8);
        assert!(detect(&e, R_INS, TAU_ALPHA, &mut raw));
        assert!(raw.is_empty());
    }

    #[test]
    fn the_free_space_around_a_lone_narrow_obstacle_is_one_gap() {
        // A post 0.15 m wide 1.5 m ahead and nothing else: the free run from one side of it
        // round the back to the other side is a gap, although its endpoints are close.
        let e = ego_from(512, |a| if a.abs() < 0.05 { 1.5 } else { f32::INFINITY });
        let mut raw = FixedVec::with_capacity(64);
        assert!(detect(&e, R_INS, TAU_ALPHA, &mut raw));
        assert_eq!(raw.len(), 1, "{raw:?}");
        assert!(raw[0].angle(512) > 1.9 * PI && !raw[0].radial, "{raw:?}");
    }

    #[test]
    fn narrow_openings_below_the_robot_width_are_not_gaps() {
        // A ring at 1 m with a 0.3 m slit (narrower than 2 r_ins = 0.4 m) ahead.
        let e = ego_from(512, |a| if (a.sin() * 1.0).abs() < 0.15 && a.cos() > 0.0 { f32::INFINITY } else { 1.0 });
        let gaps = gaps_of(&e);
        assert!(gaps.is_empty(), "{gaps:?}");
    }

    #[test]
    fn prioritisation_merges_a_radial_and_a_swept_gap_into_one_swept_gap() {
        // A near wall at 1 m on the right ends at -0.2 rad (a radial jump to 1.5 m), then a free
        // opening between 0.05 and 0.5 rad facing the same 1.5 m boundary.
        let e = ego_from(512, |a| {
            if (-1.2..-0.2).contains(&a) {
                1.0
            } else if (-0.2..0.05).contains(&a) || (0.5..1.5).contains(&a) {
                1.5
            } else if (0.05..0.5).contains(&a) {
                f32::INFINITY
            } else {
                0.9
            }
        });
        let mut raw = FixedVec::with_capacity(64);
        detect(&e, R_INS, TAU_ALPHA, &mut raw);
        assert!(raw.iter().any(|g| g.radial && g.left_type()), "{raw:?}");
        let gaps = gaps_of(&e);
        assert_eq!(gaps.len(), raw.len() - 1, "raw {raw:?} -> {gaps:?}");
        let merged = gaps
            .iter()
            .find(|g| (bearing_of(&e, g.l) + 0.2).abs() < 0.02)
            .expect("merged gap starts at the wall's end");
        assert!((bearing_of(&e, merged.r) - 0.5).abs() < 0.02, "and ends at the opening's far edge: {merged:?}");
        assert!(!merged.radial);
    }

    #[test]
    fn gaps_far_apart_are_never_merged() {
        // The radial gap at the end of a wall and a free run on the far side of the robot.
        let e = ego_from(512, |a| {
            if (-1.5..-0.2).contains(&a) {
                1.0
            } else if (-0.2..2.4).contains(&a) {
                1.6
            } else if (2.4..2.9).contains(&a) {
                f32::INFINITY
            } else {
                1.5
            }
        });
        let mut raw = FixedVec::with_capacity(64);
        detect(&e, R_INS, TAU_ALPHA, &mut raw);
        assert_eq!(gaps_of(&e).len(), raw.len(), "{raw:?}");
    }
}
