//! Plane geometry shared by both layers: points, the gridded field, convex polygons.
//!
//! Everything is `f64` in metres, in the `world` frame (x right, y up).

use serde::{Deserialize, Serialize};

/// A point or vector in the plane.
pub type Vec2 = nalgebra::Vector2<f64>;

/// Builds a [`Vec2`] from two coordinates.
#[inline]
pub fn v2(x: f64, y: f64) -> Vec2 {
    Vec2::new(x, y)
}

/// The field F: an axis-aligned rectangle divided into square grids of width `grid_size`.
///
/// Grid `(ix, iy)` is the square `[min.x + ix·D_s, min.x + (ix+1)·D_s] × [min.y + iy·D_s, …]`,
/// so its centre is `min + (ix + ½, iy + ½)·D_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    pub min: Vec2,
    pub max: Vec2,
    pub grid_size: f64,
}

/// Integer coordinates of one grid square of the field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct GridCell {
    pub ix: i32,
    pub iy: i32,
}

impl Field {
    /// Number of grid columns and rows (the field's sides are whole multiples of `grid_size`,
    /// which config validation enforces).
    pub fn grid_dims(&self) -> (i32, i32) {
        let nx = ((self.max.x - self.min.x) / self.grid_size).round() as i32;
        let ny = ((self.max.y - self.min.y) / self.grid_size).round() as i32;
        (nx, ny)
    }

    /// Centre h_i of a grid square.
    pub fn cell_centre(&self, c: GridCell) -> Vec2 {
        v2(self.min.x + (c.ix as f64 + 0.5) * self.grid_size, self.min.y + (c.iy as f64 + 0.5) * self.grid_size)
    }

    /// The grid square holding `p` (its lower and left edges belong to it).
    pub fn cell_of(&self, p: Vec2) -> GridCell {
        GridCell {
            ix: ((p.x - self.min.x) / self.grid_size).floor() as i32,
            iy: ((p.y - self.min.y) / self.grid_size).floor() as i32,
        }
    }

    /// Whether a grid index lies inside the field.
    pub fn contains_cell(&self, c: GridCell) -> bool {
        let (nx, ny) = self.grid_dims();
        c.ix >= 0 && c.iy >= 0 && c.ix < nx && c.iy < ny
    }

    /// Whether a point lies in the closed field rectangle.
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// Field area in m².
    pub fn area(&self) -> f64 {
        (self.max.x - self.min.x) * (self.max.y - self.min.y)
    }

    /// The four corners of a grid square (counter-clockwise from lower-left).
    pub fn cell_corners(&self, c: GridCell) -> [Vec2; 4] {
        let h = self.cell_centre(c);
        let d = self.grid_size / 2.0;
        [v2(h.x - d, h.y - d), v2(h.x + d, h.y - d), v2(h.x + d, h.y + d), v2(h.x - d, h.y + d)]
    }
}

/// A convex polygon with counter-clockwise vertices and no repeated or collinear vertices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvexPolygon {
    /// Vertices in counter-clockwise order, as `[x, y]`.
    pub vertices: Vec<[f64; 2]>,
}

/// 2-D cross product of (a − o) and (b − o).
#[inline]
pub fn cross(o: Vec2, a: Vec2, b: Vec2) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

impl ConvexPolygon {
    /// Convex hull of a point set (Andrew's monotone chain). Collinear points on the boundary
    /// are dropped. Fewer than three non-collinear points give a degenerate polygon (area 0).
    pub fn hull(points: &[Vec2]) -> ConvexPolygon {
        let mut pts: Vec<Vec2> = points.to_vec();
        pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
        pts.dedup_by(|a, b| a.x == b.x && a.y == b.y);
        if pts.len() < 3 {
            return ConvexPolygon { vertices: pts.iter().map(|p| [p.x, p.y]).collect() };
        }
        let mut lower: Vec<Vec2> = Vec::with_capacity(pts.len());
        for &p in &pts {
            while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
                lower.pop();
            }
            lower.push(p);
        }
        let mut upper: Vec<Vec2> = Vec::with_capacity(pts.len());
        for &p in pts.iter().rev() {
            while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
                upper.pop();
            }
            upper.push(p);
        }
        lower.pop();
        upper.pop();
        lower.extend(upper);
        ConvexPolygon { vertices: lower.iter().map(|p| [p.x, p.y]).collect() }
    }

    /// Vertex `i` as a [`Vec2`].
    #[inline]
    pub fn vertex(&self, i: usize) -> Vec2 {
        let v = self.vertices[i];
        v2(v[0], v[1])
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// True for a polygon without vertices.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// Exact area by the shoelace formula.
    pub fn area(&self) -> f64 {
        let n = self.len();
        if n < 3 {
            return 0.0;
        }
        let mut a = 0.0;
        for i in 0..n {
            let p = self.vertex(i);
            let q = self.vertex((i + 1) % n);
            a += p.x * q.y - q.x * p.y;
        }
        a / 2.0
    }

    /// Exact area centroid. A degenerate polygon gives the mean of its vertices.
    pub fn centroid(&self) -> Vec2 {
        let n = self.len();
        if n == 0 {
            return v2(0.0, 0.0);
        }
        let a = self.area();
        if n < 3 || a.abs() < 1e-300 {
            let s: Vec2 = (0..n).map(|i| self.vertex(i)).sum();
            return s / n as f64;
        }
        // Shift to the first vertex for accuracy far from the origin.
        let o = self.vertex(0);
        let (mut cx, mut cy) = (0.0, 0.0);
        for i in 0..n {
            let p = self.vertex(i) - o;
            let q = self.vertex((i + 1) % n) - o;
            let w = p.x * q.y - q.x * p.y;
            cx += (p.x + q.x) * w;
            cy += (p.y + q.y) * w;
        }
        o + v2(cx, cy) / (6.0 * a)
    }

    /// Whether `p` lies in the closed polygon (boundary included).
    pub fn contains(&self, p: Vec2) -> bool {
        let n = self.len();
        if n < 3 {
            return false;
        }
        (0..n).all(|i| cross(self.vertex(i), self.vertex((i + 1) % n), p) >= -1e-12)
    }

    /// The x-interval `[x0, x1]` where the horizontal line at height `y` meets the closed polygon,
    /// or `None` if it misses. Used to walk raster rows without per-cell tests.
    pub fn x_span_at(&self, y: f64) -> Option<(f64, f64)> {
        let n = self.len();
        if n < 3 {
            return None;
        }
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for i in 0..n {
            let a = self.vertex(i);
            let b = self.vertex((i + 1) % n);
            let (ymin, ymax) = if a.y <= b.y { (a.y, b.y) } else { (b.y, a.y) };
            if y < ymin || y > ymax {
                continue;
            }
            if a.y == b.y {
                lo = lo.min(a.x.min(b.x));
                hi = hi.max(a.x.max(b.x));
            } else {
                let x = a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y);
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }

    /// The part of the polygon where `a · q ≤ c` (one Sutherland–Hodgman pass; convex stays
    /// convex). Fewer than three vertices left: an empty polygon.
    pub fn clip_half_plane(&self, a: Vec2, c: f64) -> ConvexPolygon {
        let n = self.len();
        let mut out: Vec<[f64; 2]> = Vec::with_capacity(n + 1);
        let mut push = |q: Vec2| {
            if out.last().is_none_or(|l| (l[0] - q.x).abs() > 1e-12 || (l[1] - q.y).abs() > 1e-12) {
                out.push([q.x, q.y]);
            }
        };
        for i in 0..n {
            let (p, q) = (self.vertex(i), self.vertex((i + 1) % n));
            let (fp, fq) = (a.dot(&p) - c, a.dot(&q) - c);
            if fp <= 0.0 {
                push(p);
            }
            if (fp < 0.0 && fq > 0.0) || (fp > 0.0 && fq < 0.0) {
                push(p + (q - p) * (fp / (fp - fq)));
            }
        }
        if out.len() > 1
            && (out[0][0] - out[out.len() - 1][0]).abs() <= 1e-12
            && (out[0][1] - out[out.len() - 1][1]).abs() <= 1e-12
        {
            out.pop();
        }
        if out.len() < 3 {
            out.clear();
        }
        ConvexPolygon { vertices: out }
    }

    /// Axis-aligned bounding box `(min, max)`.
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = v2(f64::INFINITY, f64::INFINITY);
        let mut hi = v2(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for v in &self.vertices {
            lo.x = lo.x.min(v[0]);
            lo.y = lo.y.min(v[1]);
            hi.x = hi.x.max(v[0]);
            hi.y = hi.y.max(v[1]);
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(c: Vec2, s: f64) -> ConvexPolygon {
        ConvexPolygon::hull(&[
            c + v2(-s, -s),
            c + v2(s, -s),
            c + v2(s, s),
            c + v2(-s, s),
            c, // interior point is dropped
        ])
    }

    #[test]
    fn hull_of_square_with_interior_and_collinear_points() {
        let pts = [v2(0., 0.), v2(1., 0.), v2(2., 0.), v2(2., 2.), v2(0., 2.), v2(1., 1.), v2(0., 1.)];
        let h = ConvexPolygon::hull(&pts);
        assert_eq!(h.len(), 4, "{:?}", h.vertices);
        assert!((h.area() - 4.0).abs() < 1e-12);
        let c = h.centroid();
        assert!((c - v2(1.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn triangle_area_and_centroid() {
        let h = ConvexPolygon::hull(&[v2(0., 0.), v2(3., 0.), v2(0., 3.)]);
        assert!((h.area() - 4.5).abs() < 1e-12);
        assert!((h.centroid() - v2(1.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn contains_and_spans() {
        let s = square(v2(5.0, 5.0), 1.0);
        assert!(s.contains(v2(5.0, 5.0)));
        assert!(s.contains(v2(6.0, 6.0)));
        assert!(!s.contains(v2(6.01, 5.0)));
        assert_eq!(s.x_span_at(5.5), Some((4.0, 6.0)));
        assert_eq!(s.x_span_at(7.0), None);
        let t = ConvexPolygon::hull(&[v2(0., 0.), v2(2., 0.), v2(0., 2.)]);
        let (a, b) = t.x_span_at(1.0).unwrap();
        assert!((a - 0.0).abs() < 1e-12 && (b - 1.0).abs() < 1e-12);
    }

    #[test]
    fn half_plane_clip() {
        let s = square(v2(0.0, 0.0), 1.0);
        // Keep x ≤ 0.5: a 1.5 × 2 rectangle.
        let c = s.clip_half_plane(v2(1.0, 0.0), 0.5);
        assert_eq!(c.len(), 4, "{:?}", c.vertices);
        assert!((c.area() - 3.0).abs() < 1e-12);
        assert!(c.contains(v2(0.5, 1.0)) && !c.contains(v2(0.6, 0.0)));
        // A diagonal cut through two corners leaves a triangle of half the area.
        let t = s.clip_half_plane(v2(1.0, 1.0), 0.0);
        assert_eq!(t.len(), 3, "{:?}", t.vertices);
        assert!((t.area() - 2.0).abs() < 1e-12);
        // Whole polygon kept, or nothing.
        assert_eq!(s.clip_half_plane(v2(1.0, 0.0), 5.0), s);
        assert!(s.clip_half_plane(v2(1.0, 0.0), -1.0).is_empty());
    }

    #[test]
    fn field_cells() {
        let f = Field { min: v2(-0.5, -0.5), max: v2(19.5, 19.5), grid_size: 1.0 };
        assert_eq!(f.grid_dims(), (20, 20));
        assert_eq!(f.cell_centre(GridCell { ix: 0, iy: 0 }), v2(0.0, 0.0));
        assert_eq!(f.cell_centre(GridCell { ix: 19, iy: 3 }), v2(19.0, 3.0));
        assert!(!f.contains_cell(GridCell { ix: 20, iy: 0 }));
    }
}
