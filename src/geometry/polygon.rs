//! Polygons in the plane: hulls of contact points (support polygons), whether a point stands
//! inside one, and whether a footprint lies inside a region with holes (free surface).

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

/// The signed area, positive when counter-clockwise.
pub fn signed_area(polygon: &[DVec2]) -> f64 {
    let n = polygon.len();
    (0..n).map(|k| polygon[k].perp_dot(polygon[(k + 1) % n])).sum::<f64>() * 0.5
}

/// Even-odd point-in-polygon test (any simple polygon, either winding).
pub fn point_in_polygon(p: DVec2, poly: &[DVec2]) -> bool {
    let mut inside = false;
    let mut j = poly.len().saturating_sub(1);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Whether segments `a0a1` and `b0b1` cross or touch.
pub fn segments_meet(a0: DVec2, a1: DVec2, b0: DVec2, b1: DVec2) -> bool {
    let orient = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
    let (d1, d2) = (orient(b0, b1, a0), orient(b0, b1, a1));
    let (d3, d4) = (orient(a0, a1, b0), orient(a0, a1, b1));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    let on = |p: DVec2, q: DVec2, r: DVec2, d: f64| {
        d == 0.0 && r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    on(b0, b1, a0, d1) || on(b0, b1, a1, d2) || on(a0, a1, b0, d3) || on(a0, a1, b1, d4)
}

fn edges(poly: &[DVec2]) -> impl Iterator<Item = (DVec2, DVec2)> + '_ {
    (0..poly.len()).map(move |k| (poly[k], poly[(k + 1) % poly.len()]))
}

/// Whether the polygons' boundaries meet anywhere.
fn boundaries_meet(a: &[DVec2], b: &[DVec2]) -> bool {
    edges(a).any(|(a0, a1)| edges(b).any(|(b0, b1)| segments_meet(a0, a1, b0, b1)))
}

/// Whether the whole of `inner` (a footprint: any simple polygon) lies inside the region
/// bounded by `outer` less its `holes`: every corner inside, no edge crossing the boundary or
/// a hole's, and no hole inside it. Testing only the corners would let a footprint straddle a
/// concave boundary or stand over a small hole.
pub fn region_holds(outer: &[DVec2], holes: &[Vec<DVec2>], inner: &[DVec2]) -> bool {
    if !inner.iter().all(|&p| point_in_polygon(p, outer)) || boundaries_meet(outer, inner) {
        return false;
    }
    holes.iter().all(|hole| {
        !boundaries_meet(hole, inner)
            && !hole.iter().any(|&p| point_in_polygon(p, inner))
            && !inner.iter().any(|&p| point_in_polygon(p, hole))
    })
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
    fn a_footprint_lies_inside_a_region_only_whole_and_clear_of_its_holes() {
        let sq =
            |x0: f64, y0: f64, s: f64| vec![DVec2::new(x0, y0), DVec2::new(x0 + s, y0), DVec2::new(x0 + s, y0 + s), DVec2::new(x0, y0 + s)];
        // An L-shaped region: its corners all inside, a footprint may still cross the notch.
        let l: Vec<DVec2> =
            [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 2.0), (0.0, 2.0)].iter().map(|&(x, y)| DVec2::new(x, y)).collect();
        assert!(region_holds(&l, &[], &sq(0.1, 0.1, 0.5)));
        let across = [DVec2::new(0.8, 0.8), DVec2::new(1.8, 0.8), DVec2::new(1.8, 0.9), DVec2::new(0.8, 1.9)];
        assert!(across.iter().all(|&p| point_in_polygon(p, &l)), "every corner is inside");
        assert!(!region_holds(&l, &[], &across), "it crosses the notch");
        // A hole inside the footprint, the footprint inside a hole, an edge across one.
        let hole = sq(0.3, 0.3, 0.1);
        assert!(!region_holds(&l, std::slice::from_ref(&hole), &sq(0.2, 0.2, 0.4)));
        assert!(!region_holds(&l, &[sq(0.1, 0.1, 0.8)], &sq(0.3, 0.3, 0.1)));
        assert!(!region_holds(&l, std::slice::from_ref(&hole), &sq(0.35, 0.0, 0.1)));
        assert!(region_holds(&l, &[hole], &sq(0.5, 0.5, 0.2)));
        assert!(segments_meet(DVec2::ZERO, DVec2::ONE, DVec2::new(0.0, 1.0), DVec2::new(1.0, 0.0)));
        assert!(!segments_meet(DVec2::ZERO, DVec2::new(1.0, 0.0), DVec2::new(0.0, 1.0), DVec2::new(1.0, 1.0)));
    }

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
