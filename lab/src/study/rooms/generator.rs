//! The random rooms of `pegsim study rooms`.
//!
//! The generator ([`random_room`]): 5–10 points at sorted random angles on an ellipse (aspect
//! 1–2, random orientation) with radii jittered to 75–100 %, their convex hull (vertices joined
//! where an edge is shorter than 0.4 m), scaled to a random area in 20–60 m², moved to the
//! positive quadrant and rounded to the millimetre; a 1 m gate at a random place on a random
//! edge at least 2 m long, 0.5 m or more from its ends. A draw the scenario validator refuses is
//! drawn again from the same stream, so a seed always gives the same room and every room
//! returned validates.

use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{Scenario, ScenarioError};

/// Areas drawn from this range (m²).
pub const AREA_RANGE: [f64; 2] = [20.0, 60.0];
/// Gate width (m).
pub const GATE_WIDTH: f64 = 1.0;
/// The gate keeps this far from the ends of its edge (m).
const GATE_MARGIN: f64 = 0.5;
/// Hull edges shorter than this are merged away (m).
const MIN_EDGE: f64 = 0.4;
/// Draws before giving up (never reached in practice).
const MAX_DRAWS: u32 = 10_000;

/// A small, portable random number generator (splitmix64).
#[derive(Debug, Clone)]
pub struct SplitMix(u64);

impl SplitMix {
    /// Seeded.
    pub fn new(seed: u64) -> SplitMix {
        SplitMix(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in 0..n (n ≥ 1).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n.saturating_sub(1))
    }
}

/// The seed of room `k` of a study seeded `seed`.
pub fn room_seed(seed: u64, k: u32) -> u64 {
    pegsim_world::agent_seed(seed ^ 0x524f_4f4d_5345_4544, k as usize)
}

fn cross3(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull, counter-clockwise, collinear points dropped (Andrew's monotone chain).
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross3(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 1e-12
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Polygon area (positive counter-clockwise).
pub fn polygon_area(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| v[i][0] * v[(i + 1) % n][1] - v[i][1] * v[(i + 1) % n][0])
        .sum::<f64>()
        / 2.0
}

pub(super) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    pegsim_math::hypot(b[0] - a[0], b[1] - a[1])
}

/// One draw: a candidate room file (not yet validated).
fn draw(rng: &mut SplitMix, index_name: &str) -> Option<pegsim_interfaces::scenario::ScenarioFile> {
    let n = 5 + rng.below(6);
    let aspect = rng.range(1.0, 2.0);
    let rotation = rng.range(0.0, std::f64::consts::TAU);
    let mut angles: Vec<f64> = (0..n)
        .map(|_| rng.range(0.0, std::f64::consts::TAU))
        .collect();
    angles.sort_by(f64::total_cmp);
    let (s, c) = pegsim_math::sin_cos(rotation);
    let points: Vec<[f64; 2]> = angles
        .iter()
        .map(|a| {
            let r = rng.range(0.75, 1.0);
            let (sin_a, cos_a) = pegsim_math::sin_cos(*a);
            let (x, y) = (aspect * r * cos_a, r * sin_a);
            [c * x - s * y, s * x + c * y]
        })
        .collect();
    let mut hull = convex_hull(&points);
    if hull.len() < 3 {
        return None;
    }
    let target = rng.range(AREA_RANGE[0], AREA_RANGE[1]);
    let k = (target / polygon_area(&hull)).sqrt();
    for p in &mut hull {
        *p = [p[0] * k, p[1] * k];
    }
    // Merge away short edges (dropping a vertex keeps a convex polygon convex).
    let mut i = 0;
    while hull.len() > 3 && i < hull.len() {
        let j = (i + 1) % hull.len();
        if dist(hull[i], hull[j]) < MIN_EDGE {
            hull.remove(j);
            i = 0;
        } else {
            i += 1;
        }
    }
    let min = hull
        .iter()
        .fold([f64::INFINITY; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
    let round = |v: f64| (v * 1000.0).round() / 1000.0;
    let vertices: Vec<[f64; 2]> = hull
        .iter()
        .map(|p| [round(p[0] - min[0]), round(p[1] - min[1])])
        .collect();
    let m = vertices.len();
    let edges: Vec<usize> = (0..m)
        .filter(|&e| dist(vertices[e], vertices[(e + 1) % m]) >= GATE_WIDTH + 2.0 * GATE_MARGIN)
        .collect();
    if edges.is_empty() {
        return None;
    }
    let e = edges[rng.below(edges.len())];
    let (a, b) = (vertices[e], vertices[(e + 1) % m]);
    let len = dist(a, b);
    let t = rng.range(GATE_MARGIN, len - GATE_MARGIN - GATE_WIDTH);
    let at = |u: f64| {
        [
            a[0] + (b[0] - a[0]) * u / len,
            a[1] + (b[1] - a[1]) * u / len,
        ]
    };
    let mut file = Scenario::paper().source;
    file.name = Some(index_name.to_string());
    file.environment.vertices = vertices;
    file.environment.gate = [at(t), at(t + GATE_WIDTH)];
    Some(file)
}

/// A random convex room (module docs), deterministic for `seed`; it always validates.
pub fn random_room(seed: u64) -> Result<Scenario, ScenarioError> {
    let mut rng = SplitMix::new(seed);
    let name = format!("room-{seed:016x}");
    let mut last = ScenarioError::Parse("no room drawn".into());
    for _ in 0..MAX_DRAWS {
        let Some(file) = draw(&mut rng, &name) else {
            continue;
        };
        match Scenario::from_file(file) {
            Ok(s) => return Ok(s),
            Err(e) => last = e,
        }
    }
    Err(last)
}
