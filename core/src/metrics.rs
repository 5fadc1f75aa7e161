//! Section VI's metrics: occupancy ratio φ^j, robot–centroid distances and their deviation
//! from the nearest centroid. (ζ(t), travel and the minimum distance come from [`crate::world::World`].)

use crate::geom::Vec2;
use crate::region::Region;

/// φ^j = min{1, Σ_{k∈I^j} A(B_k) / A(Q^j)} per region.
pub fn occupancy_ratios(regions: &[Region], radii: &[f64], region_of_robot: &[usize]) -> Vec<f64> {
    let mut cap = vec![0.0; regions.len()];
    for (i, &j) in region_of_robot.iter().enumerate() {
        cap[j] += std::f64::consts::PI * radii[i] * radii[i];
    }
    regions.iter().zip(cap).map(|(r, c)| if r.area > 0.0 { (c / r.area).min(1.0) } else { 1.0 }).collect()
}

/// Per robot: ‖p_ib − c^j‖ to its allocated region, and that minus the distance to the nearest
/// region centroid (Fig. 7's deviation, ≥ 0).
pub fn centroid_distances(regions: &[Region], bases: &[Vec2], region_of_robot: &[usize]) -> Vec<(f64, f64)> {
    bases
        .iter()
        .zip(region_of_robot)
        .map(|(b, &j)| {
            let d = (b - regions[j].centroid).norm();
            let nearest = regions.iter().map(|r| (b - r.centroid).norm()).fold(f64::INFINITY, f64::min);
            (d, d - nearest)
        })
        .collect()
}

/// Mean and (population) variance.
pub fn mean_var(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    (m, xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{v2, ConvexPolygon};

    fn region(c: Vec2, area_side: f64) -> Region {
        let h = area_side / 2.0;
        let hull = ConvexPolygon::hull(&[c + v2(-h, -h), c + v2(h, -h), c + v2(h, h), c + v2(-h, h)]);
        Region { grids: vec![0], area: hull.area(), centroid: hull.centroid(), hull }
    }

    #[test]
    fn occupancy_is_capped() {
        let regs = [region(v2(0., 0.), 10.0), region(v2(20., 0.), 1.0)];
        let r = [1.0, 1.0, 1.0];
        let occ = occupancy_ratios(&regs, &r, &[0, 0, 1]);
        assert!((occ[0] - 2.0 * std::f64::consts::PI / 100.0).abs() < 1e-12);
        assert_eq!(occ[1], 1.0);
    }

    #[test]
    fn deviation_from_nearest() {
        let regs = [region(v2(0., 0.), 2.0), region(v2(10., 0.), 2.0)];
        let d = centroid_distances(&regs, &[v2(1., 0.), v2(1., 0.)], &[0, 1]);
        assert!((d[0].0 - 1.0).abs() < 1e-12 && d[0].1.abs() < 1e-12);
        assert!((d[1].0 - 9.0).abs() < 1e-12 && (d[1].1 - 8.0).abs() < 1e-12);
        assert_eq!(mean_var(&[1.0, 3.0]), (2.0, 1.0));
    }
}
