//! Convex polygons: ray casts (range beams), wall clearance, containment.

use crate::{cross, Vec2};

/// Slack on "this edge's line is farther than the range": far beyond the rounding of a
/// distance in a room of metres, so an edge left out can never be the one a beam hits within
/// the range.
const NEAR_SLACK: f64 = 1e-9;

/// A convex polygon with counter-clockwise vertices (validated by the scenario).
///
/// Each edge's vector and length are computed once here: the queries below run for every
/// beam of every robot every tick, and use exactly the values they would compute themselves.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    vertices: Vec<Vec2>,
    /// edges[i] = vertex i+1 − vertex i.
    edges: Vec<Vec2>,
    /// lengths[i] = |edges[i]|.
    lengths: Vec<f64>,
}

impl Polygon {
    /// Wrap vertices already validated as counter-clockwise and convex.
    pub fn new(vertices: &[[f64; 2]]) -> Polygon {
        let vertices: Vec<Vec2> = vertices.iter().map(|v| Vec2::new(v[0], v[1])).collect();
        let n = vertices.len();
        let edges: Vec<Vec2> = (0..n)
            .map(|i| vertices[(i + 1) % n] - vertices[i])
            .collect();
        let lengths = edges.iter().map(|e| e.norm()).collect();
        Polygon {
            vertices,
            edges,
            lengths,
        }
    }

    /// The vertices.
    pub fn vertices(&self) -> &[Vec2] {
        &self.vertices
    }

    /// Edge i as (start, end).
    pub fn edge(&self, i: usize) -> (Vec2, Vec2) {
        let n = self.vertices.len();
        (self.vertices[i], self.vertices[(i + 1) % n])
    }

    /// Number of edges.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// Never true for a validated polygon.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// Signed distance from `p` to the line of edge i: positive on the inner side.
    pub fn edge_distance(&self, i: usize, p: Vec2) -> f64 {
        cross(self.edges[i], p - self.vertices[i]) / self.lengths[i]
    }

    /// Smallest signed distance to any edge line: the clearance (negative outside).
    pub fn clearance(&self, p: Vec2) -> f64 {
        (0..self.len())
            .map(|i| self.edge_distance(i, p))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether `p` is inside (or on) the polygon.
    pub fn contains(&self, p: Vec2) -> bool {
        self.clearance(p) >= 0.0
    }

    /// Distance from `origin` (inside) along the unit direction `dir` to the boundary.
    /// For a convex polygon the ray leaves through exactly one edge.
    pub fn ray_cast(&self, origin: Vec2, dir: Vec2) -> f64 {
        let best = self.nearest_hit(origin, dir, (0..self.len()).map(|i| i as u32));
        if best.is_finite() {
            best
        } else {
            0.0
        }
    }

    /// The smallest distance along the ray at which it crosses one of `edges` (infinite when
    /// it crosses none). An edge farther along than the best so far cannot lower the minimum,
    /// so its second division is skipped.
    fn nearest_hit(&self, origin: Vec2, dir: Vec2, edges: impl Iterator<Item = u32>) -> f64 {
        let mut best = f64::INFINITY;
        for i in edges {
            let (a, e) = (self.vertices[i as usize], self.edges[i as usize]);
            let denom = cross(dir, e);
            if denom.abs() < 1e-15 {
                continue;
            }
            let w = a - origin;
            let t = cross(w, e) / denom;
            if !(t >= 0.0 && t <= best) {
                continue;
            }
            let s = cross(w, dir) / denom;
            if (-1e-12..=1.0 + 1e-12).contains(&s) {
                best = best.min(t);
            }
        }
        best
    }

    /// A ring of range beams from `origin`: beam i is `Some(ray_cast(origin, dirs[i]))` when
    /// that is at most `range`, else `None` — the same values bit for bit, found faster: a
    /// beam can end within `range` only on an edge whose line passes within `range` of the
    /// origin, so only those edges are cast against (in a room much larger than the range,
    /// usually none or one).
    pub fn ray_casts_within<const N: usize>(
        &self,
        origin: Vec2,
        dirs: &[Vec2; N],
        range: f64,
    ) -> [Option<f64>; N] {
        let within = |hit: f64| (hit <= range).then_some(hit);
        if self.len() > 32 {
            return dirs.map(|d| within(self.ray_cast(origin, d)));
        }
        let mut near = [0u32; 32];
        let mut n_near = 0;
        let mut clearance = f64::INFINITY;
        for i in 0..self.len() {
            let d = self.edge_distance(i, origin);
            clearance = clearance.min(d);
            if d.abs() <= range + NEAR_SLACK {
                near[n_near] = i as u32;
                n_near += 1;
            }
        }
        // Strictly inside, every ray leaves through some edge: a beam that crosses no near edge
        // ends beyond the range. Elsewhere (on or past the boundary) cast it in full.
        let inside = clearance > NEAR_SLACK;
        dirs.map(|d| {
            let best = self.nearest_hit(origin, d, near[..n_near].iter().copied());
            if best.is_finite() {
                within(best)
            } else if inside {
                None
            } else {
                within(self.ray_cast(origin, d))
            }
        })
    }

    /// Axis-aligned bounds (min, max).
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = -lo;
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::unit;
    use proptest::prelude::*;

    fn room() -> Polygon {
        Polygon::new(&[[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]])
    }

    #[test]
    fn ray_cast_hits_the_right_wall() {
        let r = room();
        assert!((r.ray_cast(Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.0)) - 5.5).abs() < 1e-12);
        assert!((r.ray_cast(Vec2::new(1.0, 1.0), Vec2::new(0.0, -1.0)) - 1.0).abs() < 1e-12);
    }

    /// A convex room: a rectangle with its corners cut by `cut` (0: the rectangle).
    fn cut_room(w: f64, h: f64, cut: f64) -> Polygon {
        if cut <= 0.0 {
            return Polygon::new(&[[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]);
        }
        Polygon::new(&[
            [cut, 0.0],
            [w - cut, 0.0],
            [w, cut],
            [w, h - cut],
            [w - cut, h],
            [cut, h],
            [0.0, h - cut],
            [0.0, cut],
        ])
    }

    #[test]
    fn ring_casts_agree_on_and_outside_the_boundary() {
        let r = room();
        let dirs: [Vec2; 16] =
            std::array::from_fn(|i| unit(i as f64 * std::f64::consts::FRAC_PI_8));
        for origin in [
            Vec2::new(0.0, 2.0),
            Vec2::new(6.5, 5.5),
            Vec2::new(3.0, -0.2),
            Vec2::new(-1.0, -1.0),
        ] {
            let fast = r.ray_casts_within(origin, &dirs, 1.0);
            for (d, got) in dirs.iter().zip(fast) {
                let full = r.ray_cast(origin, *d);
                assert_eq!(
                    got,
                    (full <= 1.0).then_some(full),
                    "origin {origin:?} dir {d:?}"
                );
            }
        }
    }

    proptest! {
        #[test]
        fn ring_casts_are_the_full_casts_bit_for_bit(
            w in 1.0f64..12.0, h in 1.0f64..12.0, cut in 0.0f64..0.45,
            fx in -0.1f64..1.1, fy in -0.1f64..1.1, a in -3.2f64..3.2, range in 0.05f64..4.0,
        ) {
            let r = cut_room(w, h, cut * w.min(h));
            let origin = Vec2::new(fx * w, fy * h);
            let dirs: [Vec2; 16] = std::array::from_fn(|i| unit(a + i as f64 * std::f64::consts::FRAC_PI_8));
            let fast = r.ray_casts_within(origin, &dirs, range);
            for (d, got) in dirs.iter().zip(fast) {
                let full = r.ray_cast(origin, *d);
                let want = (full <= range).then_some(full);
                prop_assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits));
            }
        }

        #[test]
        fn ray_end_lies_on_the_boundary(x in 0.01f64..6.49, y in 0.01f64..5.49, a in -3.2f64..3.2) {
            let r = room();
            let p = Vec2::new(x, y);
            let t = r.ray_cast(p, unit(a));
            let hit = p + unit(a) * t;
            prop_assert!(r.clearance(hit).abs() < 1e-9);
        }
    }
}
