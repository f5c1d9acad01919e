//! A frame along a centre line: any polyline (straight, curved, of any
//! heading) turned into arc length `s` along it and signed distance `d`
//! from it, positive to the left of the direction of travel, and back.
//!
//! Across a segment the frame's normal turns smoothly from the bisector at
//! one point to the bisector at the next (interpolated normals), so that
//! `s` and `d` of a point off the line are continuous where the line bends
//! and match the curve the points were sampled from: a point 3.5 m off a
//! 400 m arc sampled every metre is placed within 0.01 mm, where the nearest
//! point on a chord would be up to 4 mm off along it.
//!
//! A projection looks up the line's segments in a grid of cells around the
//! point, so it costs a few segments however long the line is; a point far
//! from the line falls back to every segment.

use std::collections::HashMap;

/// The smallest cell of a centre line's grid, m.
const GRID_CELL_M: f64 = 20.0;
/// How many rings of cells a projection searches before it looks at every
/// segment (a point that far from the line is off the road anyway).
const GRID_RINGS: i64 = 4;
/// The shortest distance between two kept points of a centre line, m: a
/// denser line is thinned to it (a chord of 0.25 m on a 100 m radius is
/// 0.08 mm from its arc), so the cost of a lane follows its length, not
/// how finely it is sampled.
pub const MIN_SPACING_M: f64 = 0.25;
/// The most points a centre line may have; a longer one is refused.
pub const MAX_POINTS: usize = 1_000_000;
/// The largest coordinate a centre line point may have, m: beyond it a
/// point is refused as absurd (UTM northings stay below 1e7 m).
pub const MAX_COORDINATE_M: f64 = 1e8;

/// Why a centre line cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    /// Fewer than two distinct points.
    #[error("fewer than two distinct points")]
    TooFewPoints,
    /// A point is NaN or infinite (or a coordinate is missing).
    #[error("point {0} is missing a coordinate or not finite")]
    NotFinite(usize),
    /// A point lies beyond [`MAX_COORDINATE_M`].
    #[error("point {0} lies more than {MAX_COORDINATE_M} m from the origin")]
    OutOfRange(usize),
    /// More than [`MAX_POINTS`] points.
    #[error("{0} points, more than the {MAX_POINTS} a centre line may have")]
    TooManyPoints(usize),
}

/// A centre line: points with their arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    points: Vec<[f64; 2]>,
    /// Arc length at each point, from the first.
    s: Vec<f64>,
    /// Each segment's unit direction and length.
    segments: Vec<([f64; 2], f64)>,
    /// The frame's unit normal (left) at each point: the bisector of its
    /// segments' normals, a segment's own at the ends.
    normals: Vec<[f64; 2]>,
    /// The segments by grid cell (the cells their bounding boxes touch).
    grid: HashMap<(i64, i64), Vec<u32>>,
    /// The grid's cell size, m.
    cell: f64,
}

/// A point in the frame: along, across, and the frame's heading there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePoint {
    /// Arc length along the frame, m.
    pub s: f64,
    /// Signed distance from it, m, positive to the left.
    pub d: f64,
    /// The frame's heading at `s`, rad (counter-clockwise from +x).
    pub heading: f64,
}

impl Polyline {
    /// The polyline through `points`, thinned to [`MIN_SPACING_M`] (the
    /// first and last points kept), or why not.
    pub fn new(points: impl IntoIterator<Item = [f64; 2]>) -> Result<Self, LineError> {
        let mut pts: Vec<[f64; 2]> = Vec::new();
        let mut last_dropped = None;
        for (i, p) in points.into_iter().enumerate() {
            if i >= MAX_POINTS {
                return Err(LineError::TooManyPoints(i + 1));
            }
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(LineError::NotFinite(i));
            }
            if p[0].abs() > MAX_COORDINATE_M || p[1].abs() > MAX_COORDINATE_M {
                return Err(LineError::OutOfRange(i));
            }
            match pts.last() {
                Some(q) if (p[0] - q[0]).hypot(p[1] - q[1]) < MIN_SPACING_M => last_dropped = Some(p),
                _ => {
                    pts.push(p);
                    last_dropped = None;
                }
            }
        }
        // The line ends where it ends: its last point replaces the last kept
        // one when that one is nearer than the spacing.
        if let Some(p) = last_dropped {
            if pts.len() >= 2 {
                *pts.last_mut().expect("two points") = p;
            } else if pts.last().is_some_and(|q| (p[0] - q[0]).hypot(p[1] - q[1]) > 1e-9) {
                pts.push(p);
            }
        }
        if pts.len() < 2 {
            return Err(LineError::TooFewPoints);
        }
        Self::through(pts)
    }

    fn through(pts: Vec<[f64; 2]>) -> Result<Self, LineError> {
        let mut s = vec![0.0];
        let mut segments = Vec::with_capacity(pts.len() - 1);
        for w in pts.windows(2) {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let len = dx.hypot(dy);
            s.push(s[s.len() - 1] + len);
            segments.push(([dx / len, dy / len], len));
        }
        let cell = (s[s.len() - 1] / segments.len() as f64).max(GRID_CELL_M);
        let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        for (i, w) in pts.windows(2).enumerate() {
            let key = |x: f64| (x / cell).floor() as i64;
            let (x0, x1) = (key(w[0][0].min(w[1][0])), key(w[0][0].max(w[1][0])));
            let (y0, y1) = (key(w[0][1].min(w[1][1])), key(w[0][1].max(w[1][1])));
            for gx in x0..=x1 {
                for gy in y0..=y1 {
                    grid.entry((gx, gy)).or_default().push(i as u32);
                }
            }
        }
        let left = |k: usize| {
            let ([ux, uy], _) = segments[k];
            [-uy, ux]
        };
        let normals = (0..pts.len())
            .map(|k| {
                if k == 0 || k == segments.len() {
                    return left(k.min(segments.len() - 1));
                }
                let (a, b) = (left(k - 1), left(k));
                let (x, y) = (a[0] + b[0], a[1] + b[1]);
                let n = x.hypot(y);
                // A line that turns right back on itself: the later segment's.
                if n < 1e-9 {
                    b
                } else {
                    [x / n, y / n]
                }
            })
            .collect();
        Ok(Self { points: pts, s, segments, normals, grid, cell })
    }

    /// Its length, m.
    pub fn length(&self) -> f64 {
        self.s[self.s.len() - 1]
    }

    /// Its points.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// The squared distance from `p` to segment `i` and where along it
    /// the nearest point lies (the end segments extended beyond the ends).
    fn to_segment(&self, i: usize, p: [f64; 2]) -> (f64, f64) {
        let ([ux, uy], len) = self.segments[i];
        let a = self.points[i];
        let (px, py) = (p[0] - a[0], p[1] - a[1]);
        let lo = if i == 0 { f64::NEG_INFINITY } else { 0.0 };
        let hi = if i == self.segments.len() - 1 { f64::INFINITY } else { len };
        let t = (px * ux + py * uy).clamp(lo, hi);
        let (cx, cy) = (px - ux * t, py - uy * t);
        (cx * cx + cy * cy, t)
    }

    /// `p` in the frame: its nearest point on the line (the end segments
    /// extended beyond the ends), the arc length there and the signed
    /// distance. The end segments first, then the grid's cells in rings
    /// around `p` until no nearer segment can be left; a point beyond the
    /// grid falls back to every segment.
    pub fn project(&self, p: [f64; 2]) -> FramePoint {
        let last = self.segments.len() - 1;
        let consider = |i: usize, best: &mut (f64, usize, f64)| {
            let (dist, t) = self.to_segment(i, p);
            if dist < best.0 || (dist == best.0 && i < best.1) {
                *best = (dist, i, t);
            }
        };
        let (dist, t) = self.to_segment(0, p);
        let mut best = (dist, 0usize, t);
        consider(last, &mut best);
        let (fx, fy) = ((p[0] / self.cell).floor(), (p[1] / self.cell).floor());
        // A point absurdly far away (or not finite) is left to the full scan.
        let near = fx.abs() < 1e12 && fy.abs() < 1e12;
        let (cx, cy) = if near { (fx as i64, fy as i64) } else { (0, 0) };
        let mut searched = false;
        for ring in (0..GRID_RINGS).take_while(|_| near) {
            for gx in cx - ring..=cx + ring {
                for gy in cy - ring..=cy + ring {
                    if (gx - cx).abs() != ring && (gy - cy).abs() != ring {
                        continue; // an inner cell, seen in an earlier ring
                    }
                    for &i in self.grid.get(&(gx, gy)).map(Vec::as_slice).unwrap_or(&[]) {
                        consider(i as usize, &mut best);
                    }
                }
            }
            // What lies beyond this ring is at least `ring` cells away.
            if best.0.sqrt() <= ring as f64 * self.cell {
                searched = true;
                break;
            }
        }
        if !searched {
            for i in 0..=last {
                consider(i, &mut best);
            }
        }
        let (_, i, t) = best;
        self.frame_point(i, t, p)
    }

    /// `p` in the frame, `t` along segment `i` being its nearest point on
    /// the line: the interpolated-normal foot on that segment, or on its
    /// neighbour when the foot lies beyond it (the point faces a bend), else
    /// (no foot within either) the nearest point.
    fn frame_point(&self, i: usize, t: f64, p: [f64; 2]) -> FramePoint {
        let last = self.segments.len() - 1;
        let near = [Some(i), if t <= 0.0 { i.checked_sub(1) } else { Some(i + 1).filter(|&k| k <= last) }];
        for k in near.into_iter().flatten() {
            if let Some(f) = self.foot(k, p) {
                return f;
            }
        }
        let ([ux, uy], _) = self.segments[i];
        let a = self.points[i];
        let d = ux * (p[1] - a[1]) - uy * (p[0] - a[0]);
        FramePoint { s: self.s[i] + t, d, heading: uy.atan2(ux) }
    }

    /// The frame's normal (unit, left) at `f` of the way along segment `i`.
    fn normal(&self, i: usize, f: f64) -> [f64; 2] {
        let (a, b) = (self.normals[i], self.normals[i + 1]);
        let (x, y) = (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]));
        let n = x.hypot(y);
        if n < 1e-12 {
            a
        } else {
            [x / n, y / n]
        }
    }

    /// `p` in the frame by segment `i`: the point of the segment whose
    /// interpolated normal passes through `p`, if it lies within the segment
    /// (or beyond the line's ends along its end segments).
    fn foot(&self, i: usize, p: [f64; 2]) -> Option<FramePoint> {
        let ([ux, uy], len) = self.segments[i];
        let a = self.points[i];
        let (wx, wy) = (p[0] - a[0], p[1] - a[1]);
        let (vx, vy) = (ux * len, uy * len);
        let (na, nb) = (self.normals[i], self.normals[i + 1]);
        let (mx, my) = (nb[0] - na[0], nb[1] - na[1]);
        let cross = |ax: f64, ay: f64, bx: f64, by: f64| ax * by - ay * bx;
        // (w - f v) x (na + f m) = 0: a quadratic in the fraction f.
        let qa = -cross(vx, vy, mx, my);
        let qb = cross(wx, wy, mx, my) - cross(vx, vy, na[0], na[1]);
        let qc = cross(wx, wy, na[0], na[1]);
        let linear = if qb.abs() > 0.0 { -qc / qb } else { f64::NAN };
        let f = if qa.abs() <= 1e-12 * qb.abs() {
            linear
        } else {
            let disc = qb * qb - 4.0 * qa * qc;
            if disc < 0.0 {
                return None;
            }
            let q = -0.5 * (qb + qb.signum() * disc.sqrt());
            let (r1, r2) = (q / qa, if q != 0.0 { qc / q } else { f64::NAN });
            // The root nearer the straight segment's answer.
            if (r1 - linear).abs() <= (r2 - linear).abs() || r2.is_nan() {
                r1
            } else {
                r2
            }
        };
        let last = self.segments.len() - 1;
        let (lo, hi) = (if i == 0 { f64::NEG_INFINITY } else { 0.0 }, if i == last { f64::INFINITY } else { 1.0 });
        if !(f >= lo && f <= hi) {
            return None;
        }
        // Beyond an end, the end segment's own normal.
        let n = self.normal(i, f.clamp(0.0, 1.0));
        let d = (wx - f * vx) * n[0] + (wy - f * vy) * n[1];
        Some(FramePoint { s: self.s[i] + f * len, d, heading: (-n[0]).atan2(n[1]) })
    }

    /// How far its heading sweeps, rad: the largest difference between two
    /// of its segments' headings, turning counted continuously along it. A
    /// line that crosses itself sweeps more than pi (the loop between the
    /// two passes turns by more than half a turn).
    pub fn sweep(&self) -> f64 {
        let (mut turned, mut lo, mut hi) = (0.0f64, 0.0f64, 0.0f64);
        for w in self.segments.windows(2) {
            let ([ax, ay], _) = w[0];
            let ([bx, by], _) = w[1];
            turned += (ax * by - ay * bx).atan2(ax * bx + ay * by);
            lo = lo.min(turned);
            hi = hi.max(turned);
        }
        hi - lo
    }

    /// The world point at `s` along and `d` across (left positive), and
    /// the heading there; beyond the ends along the end segments.
    pub fn at(&self, s: f64, d: f64) -> ([f64; 2], f64) {
        // The last point at or before `s` (the first segment before the line).
        let i = self.s.partition_point(|&x| x <= s).saturating_sub(1).min(self.points.len() - 2);
        let ([ux, uy], len) = self.segments[i];
        let t = s - self.s[i];
        let n = self.normal(i, (t / len).clamp(0.0, 1.0));
        let a = self.points[i];
        ([a[0] + ux * t + n[0] * d, a[1] + uy * t + n[1] * d], (-n[0]).atan2(n[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_projects_and_comes_back_on_straight_and_curved_lines() {
        let straight = Polyline::new([[0.0, 0.0], [100.0, 0.0]]).unwrap();
        let p = straight.project([30.0, 2.0]);
        assert!((p.s - 30.0).abs() < 1e-12 && (p.d - 2.0).abs() < 1e-12);
        let arc: Vec<[f64; 2]> = (0..=90)
            .map(|k| {
                let a = (k as f64).to_radians();
                [200.0 * a.sin() + 50.0, 200.0 - 200.0 * a.cos() - 20.0]
            })
            .collect();
        let curved = Polyline::new(arc).unwrap();
        for (s, d) in [(10.0, 0.0), (150.0, 1.75), (250.0, -3.5), (310.0, 0.5)] {
            let (xy, _) = curved.at(s, d);
            let back = curved.project(xy);
            assert!((back.s - s).abs() < 1e-6 && (back.d - d).abs() < 1e-6, "{s} {d}: {back:?}");
        }
        // Beyond the ends: along the end segments.
        let (xy, h) = straight.at(120.0, -1.0);
        assert!((xy[0] - 120.0).abs() < 1e-12 && (xy[1] + 1.0).abs() < 1e-12 && h == 0.0);
        assert!((straight.project([-5.0, 0.0]).s + 5.0).abs() < 1e-12);
    }

    /// Against geometry worked out independently: a straight line and a
    /// circular arc (sampled every metre) at headings all round the
    /// compass and far from the origin, where `s` and `d` have closed forms
    /// (along and across for the line; the angle swept times the radius and
    /// the radius minus the distance from the centre for the arc), to 1 mm.
    #[test]
    fn straight_and_curved_lines_of_any_heading_match_their_closed_forms() {
        for k in 0..24 {
            let heading = f64::from(k) * std::f64::consts::TAU / 24.0 + 0.1;
            let (ux, uy) = (heading.cos(), heading.sin());
            let origin = [3.0e5 + 17.0 * f64::from(k), -4.0e6 + 5.0 * f64::from(k)];
            // The line: 800 m long.
            let line = Polyline::new((0..=8).map(|i| {
                let t = 100.0 * f64::from(i);
                [origin[0] + ux * t, origin[1] + uy * t]
            }))
            .unwrap();
            for (s, d) in [(0.0, 0.0), (123.4, 3.5), (640.0, -7.25), (799.0, 1.0)] {
                // Left of the heading is (-uy, ux).
                let p = [origin[0] + ux * s - uy * d, origin[1] + uy * s + ux * d];
                let f = line.project(p);
                assert!((f.s - s).abs() < 1e-3 && (f.d - d).abs() < 1e-3, "line {k}: {f:?} for {s} {d}");
            }
            // The arc: radius 400 m turning left, 90 degrees, a point a metre.
            let radius = 400.0;
            let centre = [origin[0] - uy * radius, origin[1] + ux * radius];
            let start = heading - std::f64::consts::FRAC_PI_2;
            let n = (radius * std::f64::consts::FRAC_PI_2) as usize;
            let arc = Polyline::new((0..=n).map(|i| {
                let a = start + i as f64 / radius;
                [centre[0] + radius * a.cos(), centre[1] + radius * a.sin()]
            }))
            .unwrap();
            for (s, d) in [(10.0, 0.0), (200.0, 3.5), (400.0, -3.5), (600.0, 1.75)] {
                let a = start + s / radius;
                let r = radius - d;
                let p = [centre[0] + r * a.cos(), centre[1] + r * a.sin()];
                let f = arc.project(p);
                assert!((f.s - s).abs() < 1e-3 && (f.d - d).abs() < 1e-3, "arc {k}: {f:?} for {s} {d}");
            }
        }
    }

    #[test]
    fn the_grid_finds_the_segment_every_segment_would() {
        // A wiggly line of uneven segments, and points near it and far.
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts = vec![[0.0, 0.0]];
        for k in 1..300 {
            let [x, y] = pts[k - 1];
            pts.push([x + 1.0 + 30.0 * next(), y + 20.0 * (next() - 0.5)]);
        }
        let line = Polyline::new(pts).unwrap();
        for k in 0..2000 {
            let p = match k {
                0 => [1e300, -1e300],
                1 => [-1e13, 5.0],
                _ => [-500.0 + 6000.0 * next(), -300.0 + 600.0 * next()],
            };
            let brute = (0..line.segments.len())
                .map(|i| (line.to_segment(i, p), i))
                .min_by(|a, b| a.0 .0.total_cmp(&b.0 .0).then(a.1.cmp(&b.1)))
                .unwrap();
            let ((_, t), i) = brute;
            let (got, want) = (line.project(p), line.frame_point(i, t, p));
            assert!((got.s - want.s).abs() < 1e-9, "{p:?}: {} vs {}", got.s, want.s);
        }
    }

    #[test]
    fn a_line_needs_two_finite_points_in_range() {
        assert_eq!(Polyline::new([[0.0, 0.0]]), Err(LineError::TooFewPoints));
        assert_eq!(Polyline::new([[0.0, 0.0], [0.0, 0.0]]), Err(LineError::TooFewPoints));
        assert_eq!(Polyline::new([[0.0, 0.0], [f64::NAN, 1.0]]), Err(LineError::NotFinite(1)));
        assert_eq!(Polyline::new([[0.0, 0.0], [5.0, 1e308]]), Err(LineError::OutOfRange(1)));
        // Two points nearer than the spacing still make a line.
        assert_eq!(Polyline::new([[0.0, 0.0], [0.1, 0.0]]).unwrap().length(), 0.1);
    }

    #[test]
    fn a_dense_line_is_thinned_and_keeps_its_ends() {
        let dense: Vec<[f64; 2]> = (0..=100_000).map(|k| [k as f64 * 1e-3, 0.0]).collect();
        let line = Polyline::new(dense).unwrap();
        assert_eq!(line.points().len(), 401);
        assert_eq!(line.length(), 100.0);
        assert_eq!(line.points()[0], [0.0, 0.0]);
    }

    #[test]
    fn a_line_that_crosses_itself_sweeps_more_than_half_a_turn() {
        // A loop: out, round and back across itself.
        let looped: Vec<[f64; 2]> = (0..=300)
            .map(|k| {
                let a = (k as f64).to_radians();
                [100.0 * a.sin() + k as f64 * 0.2, 100.0 - 100.0 * a.cos()]
            })
            .collect();
        assert!(Polyline::new(looped).unwrap().sweep() > std::f64::consts::PI);
        // A wiggle that turns a little each way, many times, does not.
        let wiggle: Vec<[f64; 2]> = (0..2000).map(|k| [k as f64, 0.3 * ((k % 2) as f64)]).collect();
        assert!(Polyline::new(wiggle).unwrap().sweep() < 0.7);
    }
}
