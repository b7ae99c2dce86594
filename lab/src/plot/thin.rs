//! Thinning a path before it is drawn: points closer than a minimum step to the last kept one
//! are dropped, then points within a tolerance of the line through their neighbours
//! (Ramer–Douglas–Peucker). Both keep a path's first and last point, so phase segments join.

// Drawing only: nothing here feeds a game, so std math is fine (see clippy.toml).
#![allow(clippy::disallowed_methods)]

/// Drop points closer than `min_step` to the last kept one; the first and last are always kept.
pub(super) fn thin_by_distance(points: &[[f64; 2]], min_step: f64) -> Vec<[f64; 2]> {
    let mut kept: Vec<[f64; 2]> = Vec::with_capacity(points.len());
    for (i, &p) in points.iter().enumerate() {
        let is_last = i + 1 == points.len();
        match kept.last() {
            Some(&q) if !is_last && (p[0] - q[0]).hypot(p[1] - q[1]) < min_step => {}
            _ => kept.push(p),
        }
    }
    kept
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - (a[0] + t * dx)).hypot(p[1] - (a[1] + t * dy))
}

/// Ramer–Douglas–Peucker without recursion; keeps the first and last point.
pub(super) fn simplify(points: &[[f64; 2]], tolerance: f64) -> Vec<[f64; 2]> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut stack = vec![(0, points.len() - 1)];
    while let Some((first, last)) = stack.pop() {
        let mut worst = (0.0, first);
        for i in first + 1..last {
            let d = segment_distance(points[i], points[first], points[last]);
            if d > worst.0 {
                worst = (d, i);
            }
        }
        if worst.0 > tolerance {
            keep[worst.1] = true;
            stack.push((first, worst.1));
            stack.push((worst.1, last));
        }
    }
    points
        .iter()
        .zip(keep)
        .filter_map(|(&p, k)| k.then_some(p))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_ends() {
        let points: Vec<[f64; 2]> = (0..=100).map(|i| [i as f64 * 0.1, 0.0]).collect();
        let thin = thin_by_distance(&points, 1.0);
        assert_eq!(thin.first(), points.first());
        assert_eq!(thin.last(), points.last());
        assert!(thin.len() <= 12, "{}", thin.len());
        let simple = simplify(&points, 0.3);
        assert_eq!(simple, vec![[0.0, 0.0], [10.0, 0.0]]);
    }

    #[test]
    fn simplify_keeps_corners() {
        let points = [
            [0.0, 0.0],
            [5.0, 0.0],
            [10.0, 0.0],
            [10.0, 5.0],
            [10.0, 10.0],
        ];
        assert_eq!(
            simplify(&points, 0.3),
            vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]
        );
    }
}
