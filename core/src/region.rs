//! Regions Q^j: convex hull of the union of a cluster's grid squares (Section IV-A).

use crate::geom::{ConvexPolygon, Field, GridCell, Vec2};
use serde::{Deserialize, Serialize};

/// One region of the task allocation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// Indices into the targeted-grid list (M^j), ascending.
    pub grids: Vec<usize>,
    /// conv(∪ squares), counter-clockwise.
    pub hull: ConvexPolygon,
    /// A(Q^j) in m², exact.
    pub area: f64,
    /// c^j, exact area centroid.
    pub centroid: Vec2,
}

/// Builds the `l` regions from cluster labels (`labels[i]` for `targets[i]`).
///
/// Q^j is the convex hull of the four corners of every square of cluster j; the hull of a
/// union of squares equals the hull of their corners, so area and centroid are exact
/// (grid-aligned coordinates, shoelace formula). Labels `≥ l` are ignored and only the first
/// `min(targets, labels)` entries are read; a cluster with no grids gives an empty region
/// (no vertices, area 0, centroid at the origin) — K-means never produces one.
pub fn build_regions(field: &Field, targets: &[GridCell], labels: &[usize], l: usize) -> Vec<Region> {
    let mut grids: Vec<Vec<usize>> = vec![Vec::new(); l];
    for (i, &j) in labels.iter().enumerate().take(targets.len()) {
        if j < l {
            grids[j].push(i);
        }
    }
    grids
        .into_iter()
        .map(|g| {
            let corners: Vec<Vec2> = g.iter().flat_map(|&i| field.cell_corners(targets[i])).collect();
            let hull = ConvexPolygon::hull(&corners);
            let area = hull.area();
            let centroid = hull.centroid();
            Region { grids: g, hull, area, centroid }
        })
        .collect()
}

/// Σ_j A(Q^j): one row total of Table 3.
pub fn total_area(regions: &[Region]) -> f64 {
    regions.iter().map(|r| r.area).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::v2;

    fn field() -> Field {
        Field { min: v2(-0.5, -0.5), max: v2(19.5, 19.5), grid_size: 1.0 }
    }

    fn cells(xy: &[(i32, i32)]) -> Vec<GridCell> {
        xy.iter().map(|&(ix, iy)| GridCell { ix, iy }).collect()
    }

    fn one(xy: &[(i32, i32)]) -> Region {
        let t = cells(xy);
        build_regions(&field(), &t, &vec![0; t.len()], 1).remove(0)
    }

    #[test]
    fn hull_areas_of_hand_made_sets() {
        assert_eq!(one(&[(0, 0)]).area, 1.0);
        assert_eq!(one(&[(0, 0), (1, 0)]).area, 2.0);
        // L-tromino: the hull cuts the missing square's corner in half.
        assert_eq!(one(&[(0, 0), (1, 0), (0, 1)]).area, 3.5);
        // Two diagonal squares: a hexagon of 4 − 2·½.
        assert_eq!(one(&[(0, 0), (1, 1)]).area, 3.0);
        let block: Vec<(i32, i32)> = (0..3).flat_map(|x| (0..3).map(move |y| (x, y))).collect();
        let r = one(&block);
        assert_eq!(r.area, 9.0);
        assert_eq!(r.hull.len(), 4, "interior and collinear corners dropped");
    }

    #[test]
    fn centroids_by_symmetry() {
        // Grid (ix, iy) has centre (ix, iy) in this field.
        assert_eq!(one(&[(3, 4)]).centroid, v2(3.0, 4.0));
        assert!((one(&[(0, 0), (1, 0)]).centroid - v2(0.5, 0.0)).norm() < 1e-12);
        assert!((one(&[(0, 0), (1, 1)]).centroid - v2(0.5, 0.5)).norm() < 1e-12);
        let block: Vec<(i32, i32)> = (5..8).flat_map(|x| (2..5).map(move |y| (x, y))).collect();
        assert!((one(&block).centroid - v2(6.0, 3.0)).norm() < 1e-12);
        // L-tromino is symmetric about the diagonal x = y.
        let c = one(&[(0, 0), (1, 0), (0, 1)]).centroid;
        assert!((c.x - c.y).abs() < 1e-12);
    }

    #[test]
    fn regions_follow_labels_and_cover_their_squares() {
        let t = cells(&[(0, 0), (10, 10), (1, 0), (11, 10), (19, 19)]);
        let labels = [1, 0, 1, 0, 2];
        let rs = build_regions(&field(), &t, &labels, 3);
        assert_eq!(rs.len(), 3);
        assert_eq!(rs[0].grids, vec![1, 3]);
        assert_eq!(rs[1].grids, vec![0, 2]);
        assert_eq!(rs[2].grids, vec![4]);
        assert_eq!(rs.iter().map(|r| r.area).collect::<Vec<_>>(), vec![2.0, 2.0, 1.0]);
        assert_eq!(total_area(&rs), 5.0);
        for r in &rs {
            // Counter-clockwise: positive signed area; every square centre inside the hull.
            assert!(r.hull.area() > 0.0);
            for &g in &r.grids {
                assert!(r.hull.contains(field().cell_centre(t[g])));
            }
        }
    }

    #[test]
    fn empty_cluster_and_stray_labels() {
        let t = cells(&[(0, 0), (1, 0)]);
        let rs = build_regions(&field(), &t, &[0, 7], 2);
        assert_eq!(rs[0].grids, vec![0]);
        assert!(rs[1].grids.is_empty());
        assert_eq!(rs[1].area, 0.0);
        assert!(build_regions(&field(), &t, &[0, 0], 0).is_empty());
    }
}
