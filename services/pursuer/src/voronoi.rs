//! The evader's Voronoi cell among the pursuers, clipped to a convex region, with each edge
//! labelled by what made it (a wall, or the bisector with pursuer i).
//!
//! Used by the omniscient Voronoi baseline (Zhou et al. 2016: a pursuer whose cell neighbours
//! the evader's heads for the midpoint of the shared edge, which shrinks the evader's cell
//! fastest; the others head for the evader), where the region is the room the world grants.

use pegsim_geometry::walls::WallLine;
use pegsim_geometry::{v2, Vec2};

/// What an edge of a cell lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The region's boundary.
    Wall,
    /// The perpendicular bisector of the evader and pursuer `i` (index into the pursuer list).
    Pursuer(usize),
}

/// A convex cell: vertices counter-clockwise; `sides[k]` is the edge `vertices[k] → [k+1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Vertices.
    pub vertices: Vec<Vec2>,
    /// Label of each edge.
    pub sides: Vec<Side>,
}

impl Cell {
    /// A convex polygon whose every edge is a wall.
    pub fn region(vertices: &[Vec2]) -> Cell {
        Cell {
            vertices: vertices.to_vec(),
            sides: vec![Side::Wall; vertices.len()],
        }
    }

    /// The part of the cell where `normal · x >= offset`; the new edge along the line is
    /// labelled `side` (Sutherland–Hodgman, one half-plane, labels carried along).
    pub fn clip(&self, normal: Vec2, offset: f64, side: Side) -> Cell {
        let n = self.vertices.len();
        let mut out = Cell {
            vertices: Vec::with_capacity(n + 1),
            sides: Vec::with_capacity(n + 1),
        };
        let value = |p: &Vec2| normal.dot(p) - offset;
        for k in 0..n {
            let a = self.vertices[k];
            let b = self.vertices[(k + 1) % n];
            let (va, vb) = (value(&a), value(&b));
            let cut = || a + (b - a) * (va / (va - vb));
            match (va >= 0.0, vb >= 0.0) {
                (true, true) => {
                    out.vertices.push(a);
                    out.sides.push(self.sides[k]);
                }
                (true, false) => {
                    out.vertices.push(a);
                    out.sides.push(self.sides[k]);
                    // From the exit point the boundary runs along the clip line.
                    out.vertices.push(cut());
                    out.sides.push(side);
                }
                (false, true) => {
                    out.vertices.push(cut());
                    out.sides.push(self.sides[k]);
                }
                (false, false) => {}
            }
        }
        out
    }

    /// The edge labelled `side`, if the cell has one of positive length.
    pub fn edge(&self, side: Side) -> Option<(Vec2, Vec2)> {
        let n = self.vertices.len();
        (0..n)
            .filter(|&k| self.sides[k] == side)
            .map(|k| (self.vertices[k], self.vertices[(k + 1) % n]))
            .find(|(a, b)| (b - a).norm() > 1e-9)
    }
}

/// The evader's Voronoi cell among `pursuers`, inside the convex `region`: the points of the
/// region nearer the evader than every pursuer.
pub fn evader_cell(evader: Vec2, pursuers: &[Vec2], region: &[Vec2]) -> Cell {
    let mut cell = Cell::region(region);
    for (i, p) in pursuers.iter().enumerate() {
        // |x − E| ≤ |x − P|  ⇔  (E − P)·x ≥ (|E|² − |P|²) / 2.
        let normal = evader - p;
        if normal.norm() < 1e-12 {
            continue;
        }
        let offset = (evader.norm_squared() - p.norm_squared()) / 2.0;
        cell = cell.clip(normal, offset, Side::Pursuer(i));
    }
    cell
}

/// Zhou et al.'s target for pursuer `i`: the midpoint of the edge its cell shares with the
/// evader's, or the evader itself when the cells do not neighbour.
pub fn voronoi_target(evader: Vec2, pursuers: &[Vec2], i: usize, region: &[Vec2]) -> Vec2 {
    evader_cell(evader, pursuers, region)
        .edge(Side::Pursuer(i))
        .map_or(evader, |(a, b)| (a + b) / 2.0)
}

/// A square of half-width `half` round `centre`, cut by the known wall lines: the region a
/// pursuer that does not know the room can clip the evader's cell to.
pub fn region_from_walls(centre: Vec2, half: f64, walls: &[WallLine]) -> Vec<Vec2> {
    let mut cell = Cell::region(&[
        centre + Vec2::new(-half, -half),
        centre + Vec2::new(half, -half),
        centre + Vec2::new(half, half),
        centre + Vec2::new(-half, half),
    ]);
    for w in walls {
        cell = cell.clip(v2(w.normal), w.offset, Side::Wall);
    }
    cell.vertices
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Vec2> {
        vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(4.0, 0.0),
            Vec2::new(4.0, 4.0),
            Vec2::new(0.0, 4.0),
        ]
    }

    #[test]
    fn shared_edge_midpoint_on_a_constructed_case() {
        // Evader at (1, 2), pursuer 0 at (3, 2): the bisector is x = 2, cut by the square at
        // y = 0 and y = 4, so the shared edge runs (2, 0)–(2, 4) and its midpoint is (2, 2).
        let e = Vec2::new(1.0, 2.0);
        let ps = [Vec2::new(3.0, 2.0)];
        let t = voronoi_target(e, &ps, 0, &square());
        assert!((t - Vec2::new(2.0, 2.0)).norm() < 1e-12, "{t}");
    }

    #[test]
    fn the_shared_edge_is_cut_by_the_other_bisectors() {
        // A second pursuer at (1, 0.4) adds the bisector y = 1.2 below the evader at (1, 2); the
        // edge with pursuer 0 on x = 2 then runs from y = 1.2 to y = 4: its midpoint is (2, 2.6).
        let e = Vec2::new(1.0, 2.0);
        let ps = [Vec2::new(3.0, 2.0), Vec2::new(1.0, 0.4)];
        let t = voronoi_target(e, &ps, 0, &square());
        assert!((t - Vec2::new(2.0, 2.6)).norm() < 1e-12, "{t}");
        let t1 = voronoi_target(e, &ps, 1, &square());
        // Pursuer 1's edge on y = 1.2 runs from x = 0 to x = 2: midpoint (1, 1.2).
        assert!((t1 - Vec2::new(1.0, 1.2)).norm() < 1e-12, "{t1}");
    }

    #[test]
    fn a_pursuer_that_does_not_neighbour_heads_for_the_evader() {
        // Pursuer 1 at (3.8, 2) is hidden behind pursuer 0 at (2, 2) as seen from (1, 2).
        let e = Vec2::new(1.0, 2.0);
        let ps = [Vec2::new(2.0, 2.0), Vec2::new(3.8, 2.0)];
        let cell = evader_cell(e, &ps, &square());
        assert!(cell.edge(Side::Pursuer(1)).is_none());
        assert_eq!(voronoi_target(e, &ps, 1, &square()), e);
        // Every cell vertex is inside the square and no nearer pursuer 0 than the evader.
        for v in &cell.vertices {
            assert!((v - e).norm() <= (v - ps[0]).norm() + 1e-9);
            assert!(v.x >= -1e-12 && v.x <= 4.0 + 1e-12);
        }
    }
}
