//! Convex polygons in the plane: hulls of contact points (support polygons) and whether a
//! point stands inside one.

use glam::DVec2;

/// The convex hull of `points`, counter-clockwise, without collinear corners (empty when
/// there are fewer than 3 distinct points). Andrew's monotone chain: exact on the repeated and
/// collinear points contact regions are full of (quickhull's 2D hull misorders those).
pub fn convex_polygon(points: &[DVec2]) -> Vec<DVec2> {
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    sorted.dedup();
    if sorted.len() < 3 {
        return Vec::new();
    }
    let turn = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<DVec2> = Vec::with_capacity(2 * sorted.len());
    for pass in 0..2 {
        let start = hull.len();
        let chain = |p: DVec2, hull: &mut Vec<DVec2>| {
            while hull.len() >= start + 2 && turn(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        };
        if pass == 0 {
            sorted.iter().for_each(|&p| chain(p, &mut hull));
        } else {
            sorted.iter().rev().for_each(|&p| chain(p, &mut hull));
        }
        hull.pop(); // each chain's last point starts the other
    }
    if hull.len() < 3 {
        return Vec::new();
    }
    hull
}

fn signed_area(polygon: &[DVec2]) -> f64 {
    let n = polygon.len();
    (0..n).map(|k| polygon[k].perp_dot(polygon[(k + 1) % n])).sum::<f64>() * 0.5
}

pub fn polygon_area(polygon: &[DVec2]) -> f64 {
    signed_area(polygon).abs()
}

/// Whether `p` lies strictly inside the counter-clockwise convex `polygon`.
pub fn inside_convex(polygon: &[DVec2], p: DVec2) -> bool {
    let n = polygon.len();
    n >= 3 && (0..n).all(|k| (polygon[(k + 1) % n] - polygon[k]).perp_dot(p - polygon[k]) > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_helpers() {
        let square = [DVec2::new(0.0, 0.0), DVec2::new(0.0, 1.0), DVec2::new(1.0, 1.0), DVec2::new(1.0, 0.0), DVec2::new(0.5, 0.5)];
        let hull = convex_polygon(&square);
        assert_eq!(hull.len(), 4);
        assert!((polygon_area(&hull) - 1.0).abs() < 1e-6);
        assert!(inside_convex(&hull, DVec2::new(0.3, 0.7)));
        assert!(!inside_convex(&hull, DVec2::new(1.3, 0.7)));
    }

    #[test]
    fn repeated_and_collinear_points_give_a_clean_hull() {
        let mut points = Vec::new();
        for k in 0..=10 {
            let t = k as f64 / 10.0;
            for p in [DVec2::new(t, 0.0), DVec2::new(t, 0.2), DVec2::new(t, 0.1)] {
                points.push(p);
                points.push(p);
            }
        }
        let hull = convex_polygon(&points);
        assert_eq!(hull.len(), 4, "{hull:?}");
        assert!((polygon_area(&hull) - 0.2).abs() < 1e-12);
        assert!(inside_convex(&hull, DVec2::new(0.5, 0.03)) && !inside_convex(&hull, DVec2::new(0.5, 0.21)));
    }
}
