//! Convex polygons: ray casts (range beams), wall clearance, containment.

use crate::{cross, Vec2};

/// A convex polygon with counter-clockwise vertices (validated by the scenario).
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    vertices: Vec<Vec2>,
}

impl Polygon {
    /// Wrap vertices already validated as counter-clockwise and convex.
    pub fn new(vertices: &[[f64; 2]]) -> Polygon {
        Polygon {
            vertices: vertices.iter().map(|v| Vec2::new(v[0], v[1])).collect(),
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
        let (a, b) = self.edge(i);
        let e = b - a;
        cross(e, p - a) / e.norm()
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
        let mut best = f64::INFINITY;
        for i in 0..self.len() {
            let (a, b) = self.edge(i);
            let e = b - a;
            let denom = cross(dir, e);
            if denom.abs() < 1e-15 {
                continue;
            }
            let w = a - origin;
            let t = cross(w, e) / denom;
            let s = cross(w, dir) / denom;
            if t >= 0.0 && (-1e-12..=1.0 + 1e-12).contains(&s) {
                best = best.min(t);
            }
        }
        if best.is_finite() {
            best
        } else {
            0.0
        }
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

    proptest! {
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
