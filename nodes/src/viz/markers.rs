//! The display messages' builders, pure (state / assignments / positions → message), so they
//! are tested without DDS: each region's φ as a `nav_msgs/OccupancyGrid` (published by
//! `density_server`) and swarm_viz's `visualization_msgs/MarkerArray`; the geometry is
//! coverage-core's (`region_row`, `voronoi_cell`).

use crate::conv::{vec2, FRAME};
use coverage_core::coverage::{voronoi_cell, Sensor};
use coverage_core::density::{region_row, DensityState};
use coverage_core::geom::{v2, ConvexPolygon, Vec2};
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::geometry_msgs::{Point, Pose, Vector3};
use coverage_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use coverage_msgs::std_msgs::{ColorRGBA, Header};
use coverage_msgs::visualization_msgs::{Marker, MarkerArray};
use std::collections::VecDeque;

/// Trajectory points are kept this far apart in sim time (80 points for 20 s).
pub const TRAIL_EVERY_S: f64 = 0.25;

/// Display samples are kept below this (Fast DDS loses large samples): grids are downsampled,
/// marker arrays above it are warned about.
pub const SAMPLE_LIMIT_BYTES: usize = 64 * 1024;

/// OccupancyGrid bytes besides the cells (header, metadata, sequence length), rounded up.
const GRID_OVERHEAD_BYTES: usize = 128;

/// The smallest integer factor f for which a ⌈nx/f⌉×⌈ny/f⌉ grid fits in `limit` bytes.
pub fn grid_factor(nx: i32, ny: i32, limit: usize) -> u32 {
    let (nx, ny) = (nx.max(1) as usize, ny.max(1) as usize);
    let mut f = 1;
    while nx.div_ceil(f) * ny.div_ceil(f) + GRID_OVERHEAD_BYTES > limit && f < nx.max(ny) {
        f += 1;
    }
    f as u32
}

/// φ of a region in frame `world`: round(100·φ) (φ ≤ 1 by config validation), -1 for cells whose
/// centre is outside the hull. With `factor` f > 1 a cell is the mean over the region cells of an
/// f×f block (resolution f·res); origin = the raster's lower-left corner.
pub fn density_grid(state: &DensityState, stamp: Time, factor: u32) -> OccupancyGrid {
    let m = state.model();
    let g = m.geom;
    let f = factor.max(1) as usize;
    let (w, h) = ((g.nx.max(0) as usize).div_ceil(f), (g.ny.max(0) as usize).div_ceil(f));
    let mut sum = vec![0.0f64; w * h];
    let mut count = vec![0u32; w * h];
    for iy in 0..g.ny {
        let Some((a, b)) = region_row(&m.raster, iy) else { continue };
        let row = iy as usize / f * w;
        for ix in a..=b {
            let c = row + ix as usize / f;
            sum[c] += state.value(g.index(ix, iy));
            count[c] += 1;
        }
    }
    let data = sum
        .iter()
        .zip(&count)
        .map(|(s, &c)| if c == 0 { -1 } else { (100.0 * s / f64::from(c)).round().clamp(0.0, 100.0) as i8 })
        .collect();
    OccupancyGrid {
        header: Header::new(stamp, FRAME),
        info: MapMetaData {
            map_load_time: stamp,
            resolution: (g.res * f as f64) as f32,
            width: w as u32,
            height: h as u32,
            origin: Pose { position: Point::xy(g.origin[0], g.origin[1]), ..Pose::default() },
        },
        data,
    }
}

// ---- markers ----

pub const NS_GRIDS: &str = "grids";
pub const NS_HULLS: &str = "hulls";
pub const NS_CENTROIDS: &str = "centroids";
pub const NS_ROBOTS: &str = "robots";
pub const NS_SENSING: &str = "sensing";
pub const NS_VORONOI: &str = "voronoi";
pub const NS_TRAJECTORIES: &str = "trajectories";

/// Segments of a sensing circle (the strip has one more point: it is closed).
pub const CIRCLE_SEGMENTS: usize = 48;

/// Heights (m) that layer the markers above the density map (drawn at z = 0).
const Z_GRIDS: f64 = 0.01;
const Z_LINES: f64 = 0.05;
const Z_ROBOTS: f64 = 0.15;

/// Region colours (matplotlib's tab10), cycled by region index.
const PALETTE: [[f32; 3]; 10] = [
    [0.122, 0.467, 0.706],
    [1.000, 0.498, 0.055],
    [0.173, 0.627, 0.173],
    [0.839, 0.153, 0.157],
    [0.580, 0.404, 0.741],
    [0.549, 0.337, 0.294],
    [0.890, 0.467, 0.761],
    [0.498, 0.498, 0.498],
    [0.737, 0.741, 0.133],
    [0.090, 0.745, 0.812],
];

/// Colour of region `region` (1-based); robots without a region are grey.
pub fn region_colour(region: Option<u32>, alpha: f32) -> ColorRGBA {
    match region {
        Some(j) if j >= 1 => {
            let [r, g, b] = PALETTE[(j as usize - 1) % PALETTE.len()];
            ColorRGBA::new(r, g, b, alpha)
        }
        _ => ColorRGBA::new(0.6, 0.6, 0.6, alpha),
    }
}

/// The robots' recent positions, one sample every `every_s` of sim time over the last `window_s`,
/// for the `trajectories` markers.
#[derive(Clone, Debug)]
pub struct Trails {
    window_s: f64,
    every_s: f64,
    samples: VecDeque<(f64, Vec<Vec2>)>,
}

impl Trails {
    pub fn new(window_s: f64, every_s: f64) -> Trails {
        Trails { window_s, every_s, samples: VecDeque::new() }
    }

    /// Positions at sim time `t_s`: kept if `every_s` after the last kept sample; samples older
    /// than `window_s` are dropped. A time going back or a new team size (sim restarted) clears.
    pub fn push(&mut self, t_s: f64, pos: &[Vec2]) {
        if let Some((t, p)) = self.samples.back() {
            if t_s < *t || p.len() != pos.len() {
                self.samples.clear();
            } else if t_s < t + self.every_s {
                return;
            }
        }
        self.samples.push_back((t_s, pos.to_vec()));
        while self.samples.front().is_some_and(|(t, _)| *t < t_s - self.window_s) {
            self.samples.pop_front();
        }
    }

    /// Robot `i`'s kept positions, oldest first.
    pub fn of(&self, i: usize) -> impl Iterator<Item = Vec2> + '_ {
        self.samples.iter().filter_map(move |(_, p)| p.get(i).copied())
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// What one MarkerArray shows.
#[derive(Clone, Copy, Debug)]
pub struct VizInput<'a> {
    pub stamp: Time,
    /// The latest assignment of each region known (validated; any order).
    pub assignments: &'a [RegionAssignment],
    /// Every robot's position, id order.
    pub positions: &'a [Vec2],
    pub trails: &'a Trails,
}

fn marker(stamp: Time, ns: &str, id: u32, kind: i32, color: ColorRGBA, scale: [f64; 3]) -> Marker {
    Marker {
        header: Header::new(stamp, FRAME),
        ns: ns.to_owned(),
        id: id as i32,
        marker_type: kind,
        action: Marker::ADD,
        scale: Vector3::new(scale[0], scale[1], scale[2]),
        color,
        ..Marker::default()
    }
}

/// Removes a marker whose geometry is empty (a strip of fewer than two points) this time.
fn delete(stamp: Time, ns: &str, id: u32) -> Marker {
    Marker {
        header: Header::new(stamp, FRAME),
        ns: ns.to_owned(),
        id: id as i32,
        action: Marker::DELETE,
        ..Marker::default()
    }
}

fn at(p: Vec2, z: f64) -> Point {
    Point::new(p.x, p.y, z)
}

/// Polygon vertices and the first one again (a closed LINE_STRIP).
fn closed(vertices: impl IntoIterator<Item = Vec2>, z: f64) -> Vec<Point> {
    let mut pts: Vec<Point> = vertices.into_iter().map(|v| at(v, z)).collect();
    if let Some(&first) = pts.first() {
        pts.push(first);
    }
    pts
}

/// A closed circle of `CIRCLE_SEGMENTS` chords.
fn circle(c: Vec2, r: f64, z: f64) -> Vec<Point> {
    closed((0..CIRCLE_SEGMENTS).map(|k| c + unit(k) * r), z)
}

fn unit(k: usize) -> Vec2 {
    let a = std::f64::consts::TAU * k as f64 / CIRCLE_SEGMENTS as f64;
    v2(a.cos(), a.sin())
}

fn hull_of(a: &RegionAssignment) -> ConvexPolygon {
    ConvexPolygon { vertices: a.hull.iter().map(|p| [p.x, p.y]).collect() }
}

/// The swarm's MarkerArray. Ids are stable (0 for `grids`, the region index for `hulls` and
/// `centroids`, the robot id for the per-robot namespaces), so RViz updates markers in place.
/// Robots without a known region get a grey sphere and no sensing circle or Voronoi cell.
pub fn swarm_markers(inp: &VizInput<'_>) -> MarkerArray {
    let stamp = inp.stamp;
    let n = inp.positions.len();
    let mut out = Vec::with_capacity(1 + 2 * inp.assignments.len() + 4 * n);
    // Robot index → (assignment, radius).
    let mut task: Vec<Option<(&RegionAssignment, f64)>> = vec![None; n];
    for a in inp.assignments {
        for (&id, &r) in a.robot_ids.iter().zip(&a.robot_radii_m) {
            if let Some(t) = (id as usize).checked_sub(1).and_then(|i| task.get_mut(i)) {
                *t = Some((a, r));
            }
        }
    }

    let mut grids =
        marker(stamp, NS_GRIDS, 0, Marker::CUBE_LIST, ColorRGBA::new(1.0, 1.0, 1.0, 0.35), [1.0, 1.0, 0.02]);
    for a in inp.assignments {
        grids.scale = Vector3::new(a.grid_size_m, a.grid_size_m, 0.02);
        let c = region_colour(Some(a.region_index), 0.35);
        grids.points.extend(a.grid_centres.iter().map(|p| at(vec2(p), Z_GRIDS)));
        grids.colors.extend(std::iter::repeat_n(c, a.grid_centres.len()));
    }
    out.push(if grids.points.is_empty() { delete(stamp, NS_GRIDS, 0) } else { grids });

    for a in inp.assignments {
        let j = a.region_index;
        let mut hull = marker(stamp, NS_HULLS, j, Marker::LINE_STRIP, region_colour(Some(j), 1.0), [0.08, 0.0, 0.0]);
        hull.points = closed(a.hull.iter().map(vec2), Z_LINES);
        out.push(hull);
        let d = 0.4;
        let mut c = marker(stamp, NS_CENTROIDS, j, Marker::SPHERE, region_colour(Some(j), 0.9), [d, d, d]);
        c.pose.position = at(vec2(&a.centroid), Z_LINES);
        out.push(c);
    }

    for (i, &p) in inp.positions.iter().enumerate() {
        let id = i as u32 + 1;
        let region = task[i].map(|(a, _)| a.region_index);
        let d = 0.3;
        let mut s = marker(stamp, NS_ROBOTS, id, Marker::SPHERE, region_colour(region, 1.0), [d, d, d]);
        s.pose.position = at(p, Z_ROBOTS);
        out.push(s);

        match task[i] {
            Some((a, r)) => {
                let mut c =
                    marker(stamp, NS_SENSING, id, Marker::LINE_STRIP, region_colour(region, 0.8), [0.03, 0.0, 0.0]);
                c.points = circle(p, r, Z_LINES);
                out.push(c);
                let mates: Vec<Vec2> = a
                    .robot_ids
                    .iter()
                    .filter(|&&k| k != id)
                    .filter_map(|&k| inp.positions.get((k as usize).wrapping_sub(1)).copied())
                    .collect();
                let cell = voronoi_cell(&hull_of(a), &Sensor { position: p, radius: r, neighbours: &mates });
                if cell.is_empty() {
                    out.push(delete(stamp, NS_VORONOI, id));
                } else {
                    let mut v =
                        marker(stamp, NS_VORONOI, id, Marker::LINE_STRIP, region_colour(region, 0.6), [0.04, 0.0, 0.0]);
                    v.points = closed((0..cell.len()).map(|k| cell.vertex(k)), Z_LINES);
                    out.push(v);
                }
            }
            None => {
                out.push(delete(stamp, NS_SENSING, id));
                out.push(delete(stamp, NS_VORONOI, id));
            }
        }

        let mut pts: Vec<Point> = inp.trails.of(i).map(|q| at(q, Z_LINES)).collect();
        if pts.last().is_none_or(|l| l.x != p.x || l.y != p.y) {
            pts.push(at(p, Z_LINES));
        }
        if pts.len() < 2 {
            out.push(delete(stamp, NS_TRAJECTORIES, id));
        } else {
            let mut t =
                marker(stamp, NS_TRAJECTORIES, id, Marker::LINE_STRIP, region_colour(region, 0.5), [0.02, 0.0, 0.0]);
            t.points = pts;
            out.push(t);
        }
    }
    MarkerArray { markers: out }
}

/// Rough CDR size of a MarkerArray (for the size warning; the unit tests measure it exactly).
pub fn marker_array_bytes(m: &MarkerArray) -> usize {
    m.markers.iter().map(|k| 260 + k.ns.len() + 24 * k.points.len() + 16 * k.colors.len()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{Plan, Selection};
    use coverage_core::coverage::Sensor;
    use coverage_core::density::{DensityModel, DensityParams};
    use ros2_client::dds::rustdds::{no_key::SerializerAdapter, CDRSerializerAdapter};
    use std::collections::BTreeMap;
    use std::sync::Arc;

    fn cdr_len<T: serde::Serialize>(m: &T) -> usize {
        CDRSerializerAdapter::<T>::to_bytes(m).expect("CDR").len() + 4
    }

    fn paper_plan(l: usize) -> Plan {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml");
        let cfg = crate::plan::load_config(&path).unwrap();
        Selection::new(cfg, "clustered-heterogeneous", Some(l), 0).unwrap().prepare().unwrap()
    }

    fn triangle_model() -> Arc<DensityModel> {
        let p = DensityParams {
            floor: 0.3,
            gain: 0.433,
            sigma_m: 0.5,
            sensing_rate_per_s: 2.5,
            recovery_rate_per_s: 0.06,
            resolution_m: 0.25,
        };
        let hull = ConvexPolygon::hull(&[v2(0.0, 0.0), v2(4.0, 0.0), v2(0.0, 3.0)]);
        Arc::new(DensityModel::new(&p, &hull, &[v2(0.5, 0.5), v2(1.5, 0.5)], 1.0, v2(0.0, 0.0), 0.02))
    }

    #[test]
    fn grid_factor_is_the_smallest_that_fits() {
        assert_eq!(grid_factor(160, 160, SAMPLE_LIMIT_BYTES), 1);
        assert_eq!(grid_factor(200, 200, SAMPLE_LIMIT_BYTES), 1);
        assert_eq!(grid_factor(400, 400, SAMPLE_LIMIT_BYTES), 2);
        for (nx, ny) in [(257, 256), (2064, 2064), (5000, 3)] {
            let f = grid_factor(nx, ny, SAMPLE_LIMIT_BYTES) as usize;
            let cells = |f: usize| (nx as usize).div_ceil(f) * (ny as usize).div_ceil(f);
            assert!(cells(f) + GRID_OVERHEAD_BYTES <= SAMPLE_LIMIT_BYTES, "{nx}×{ny}: f = {f}");
            assert!(f == 1 || cells(f - 1) + GRID_OVERHEAD_BYTES > SAMPLE_LIMIT_BYTES, "{nx}×{ny}: f = {f}");
        }
    }

    #[test]
    fn density_grid_scales_phi_and_marks_cells_outside_unknown() {
        let m = triangle_model();
        let mut st = DensityState::new(m.clone());
        let sensor = Sensor { position: v2(1.0, 1.0), radius: 0.8, neighbours: &[] };
        for _ in 0..50 {
            st.step(std::slice::from_ref(&sensor), &[]);
        }
        let g = density_grid(&st, Time::new(1, 0), 1);
        assert_eq!(g.header.frame_id, "world");
        assert_eq!((g.info.width, g.info.height), (16, 12));
        assert_eq!(g.data.len(), 16 * 12);
        assert_eq!(g.info.resolution, 0.25);
        assert_eq!((g.info.origin.position.x, g.info.origin.position.y), (0.0, 0.0));
        let (mut inside, mut decayed) = (0, 0);
        for iy in 0..12 {
            for ix in 0..16 {
                let v = g.data[iy * 16 + ix];
                let c = v2(0.125 + 0.25 * ix as f64, 0.125 + 0.25 * iy as f64);
                if m.hull.contains(c) {
                    inside += 1;
                    let i = m.geom.index(ix as i32, iy as i32);
                    assert_eq!(v, (100.0 * st.value(i)).round() as i8, "cell ({ix}, {iy})");
                    if (c - sensor.position).norm() < 0.7 {
                        decayed += 1;
                        assert!(f64::from(v) < 100.0 * m.phi_hat[i] * 0.5, "cell ({ix}, {iy}) did not decay: {v}");
                    }
                } else {
                    assert_eq!(v, -1, "cell ({ix}, {iy}) is outside the hull");
                }
            }
        }
        assert_eq!(inside, m.region_cells());
        assert!(decayed > 10, "{decayed}");
        // Downsampled by 3: ⌈16/3⌉ × ⌈12/3⌉, each cell the mean of the region cells of its block.
        let d = density_grid(&st, Time::new(1, 0), 3);
        assert_eq!((d.info.width, d.info.height, d.data.len()), (6, 4, 24));
        assert_eq!(d.info.resolution, 0.75);
        let (mut s, mut k) = (0.0, 0);
        for iy in 0..3 {
            for ix in 0..3 {
                if m.hull.contains(v2(0.125 + 0.25 * ix as f64, 0.125 + 0.25 * iy as f64)) {
                    s += st.value(m.geom.index(ix, iy));
                    k += 1;
                }
            }
        }
        assert_eq!(d.data[0], (100.0 * s / k as f64).round() as i8);
        assert_eq!(d.data[5], -1, "the block at the triangle's far corner holds no region cell");
    }

    #[test]
    fn paper_grids_fit_without_downsampling() {
        // ℓ = 1: the largest region of the paper's clustered scenario, at the default 0.125 m.
        let plan = paper_plan(1);
        let model = plan.prepared.partitions[&1].models[0].clone();
        assert!(model.geom.nx <= 160 && model.geom.ny <= 160, "{:?}", model.geom);
        assert_eq!(grid_factor(model.geom.nx, model.geom.ny, SAMPLE_LIMIT_BYTES), 1);
        let g = density_grid(&DensityState::new(model.clone()), Time::ZERO, 1);
        let bytes = cdr_len(&g);
        assert!(bytes < SAMPLE_LIMIT_BYTES, "{bytes} B");
        assert!(g.data.iter().all(|&v| v == -1 || (0..=100).contains(&v)));
        assert!(g.data.iter().filter(|&&v| v >= 0).count() == model.region_cells());
    }

    /// The paper's ℓ = 3 assignments with every robot placed near its region's centroid.
    fn paper_scene() -> (Vec<RegionAssignment>, Vec<Vec2>, Trails) {
        let plan = paper_plan(3);
        let (bases, _) = plan.allocate();
        let asg = plan.region_assignments(Time::ZERO);
        let mut pos = vec![v2(0.0, 0.0); bases.len()];
        for r in &asg {
            for (k, &id) in r.robot_ids.iter().enumerate() {
                pos[id as usize - 1] = vec2(&r.centroid) + v2(0.9 * k as f64, 0.4 * k as f64);
            }
        }
        let mut trails = Trails::new(20.0, TRAIL_EVERY_S);
        for s in 0..=1500 {
            let t = s as f64 * 0.02;
            let p: Vec<Vec2> = pos.iter().map(|q| q + v2(0.5 * (t * 0.3).sin(), 0.5 * (t * 0.2).cos())).collect();
            trails.push(t, &p);
        }
        (asg, pos, trails)
    }

    fn by_ns(m: &MarkerArray) -> BTreeMap<&str, Vec<&Marker>> {
        let mut out: BTreeMap<&str, Vec<&Marker>> = BTreeMap::new();
        for k in &m.markers {
            out.entry(k.ns.as_str()).or_default().push(k);
        }
        out
    }

    #[test]
    fn markers_of_the_paper_scene() {
        let (asg, pos, trails) = paper_scene();
        let (n, l) = (pos.len(), asg.len());
        let m =
            swarm_markers(&VizInput { stamp: Time::new(30, 0), assignments: &asg, positions: &pos, trails: &trails });
        let ns = by_ns(&m);
        let count = |s: &str| ns.get(s).map_or(0, Vec::len);
        assert_eq!(
            [NS_GRIDS, NS_HULLS, NS_CENTROIDS, NS_ROBOTS, NS_SENSING, NS_VORONOI, NS_TRAJECTORIES].map(count),
            [1, l, l, n, n, n, n]
        );
        assert!(m.markers.iter().all(|k| k.header.frame_id == "world" && k.action == Marker::ADD));
        // Stable, unique ids per namespace.
        let mut ids: Vec<(&str, i32)> = m.markers.iter().map(|k| (k.ns.as_str(), k.id)).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), m.markers.len());
        // Grids: one cube per targeted grid, coloured per point.
        let g = ns[NS_GRIDS][0];
        assert_eq!(g.marker_type, Marker::CUBE_LIST);
        assert_eq!(g.points.len(), asg.iter().map(|a| a.grid_centres.len()).sum::<usize>());
        assert_eq!(g.colors.len(), g.points.len());
        for a in &asg {
            let j = a.region_index as i32;
            let h = ns[NS_HULLS].iter().find(|k| k.id == j).unwrap();
            assert_eq!(h.marker_type, Marker::LINE_STRIP);
            assert_eq!(h.points.len(), a.hull.len() + 1);
            assert_eq!(h.points.first(), h.points.last(), "region {j}: hull not closed");
            let c = ns[NS_CENTROIDS].iter().find(|k| k.id == j).unwrap();
            assert_eq!(c.marker_type, Marker::SPHERE);
            assert_eq!((c.pose.position.x, c.pose.position.y), (a.centroid.x, a.centroid.y));
            let hull = hull_of(a);
            for (k, &id) in a.robot_ids.iter().enumerate() {
                let p = pos[id as usize - 1];
                let r = a.robot_radii_m[k];
                let s = ns[NS_SENSING].iter().find(|m| m.id == id as i32).unwrap();
                assert_eq!(s.points.len(), CIRCLE_SEGMENTS + 1);
                assert_eq!(s.points.first(), s.points.last());
                for q in &s.points {
                    assert!(((v2(q.x, q.y) - p).norm() - r).abs() < 1e-9, "robot {id}: circle point off R = {r}");
                }
                // The Voronoi cell: closed, inside the region, holds the robot, and every vertex is
                // no nearer to a teammate within 2R than to the robot.
                let v = ns[NS_VORONOI].iter().find(|m| m.id == id as i32).unwrap();
                assert_eq!(v.points.first(), v.points.last());
                let verts: Vec<Vec2> = v.points.iter().map(|q| v2(q.x, q.y)).collect();
                let cell = ConvexPolygon { vertices: verts[..verts.len() - 1].iter().map(|q| [q.x, q.y]).collect() };
                assert!(cell.contains(p), "robot {id} outside its cell");
                for q in &verts {
                    assert!(hull.contains(*q) || hull.vertices.iter().any(|h| (v2(h[0], h[1]) - q).norm() < 1e-9));
                    for &o in a.robot_ids.iter().filter(|&&o| o != id) {
                        let po = pos[o as usize - 1];
                        if (po - p).norm() <= 2.0 * r {
                            assert!((q - p).norm() <= (q - po).norm() + 1e-9, "robot {id}: vertex nearer to {o}");
                        }
                    }
                }
                let robot = ns[NS_ROBOTS].iter().find(|m| m.id == id as i32).unwrap();
                assert_eq!((robot.pose.position.x, robot.pose.position.y), (p.x, p.y));
                assert_eq!(robot.color, region_colour(Some(a.region_index), 1.0));
                // Trajectory: poses every 0.02 s kept every 13th (0.26 s ≥ 0.25 s): the last 20 s
                // hold ⌊20 / 0.26⌋ + 1 = 77 points; then the current position.
                let t = ns[NS_TRAJECTORIES].iter().find(|m| m.id == id as i32).unwrap();
                assert_eq!(t.points.len(), 77 + 1);
                let last = t.points.last().unwrap();
                assert_eq!((last.x, last.y), (p.x, p.y));
            }
        }
        let bytes = cdr_len(&m);
        assert!(bytes < SAMPLE_LIMIT_BYTES, "{bytes} B");
        let est = marker_array_bytes(&m);
        assert!(est >= bytes && est < bytes * 3 / 2, "estimate {est} vs {bytes}");
    }

    #[test]
    fn robots_without_region_or_cell_get_deletes() {
        let hull = [Point::xy(0.0, 0.0), Point::xy(1.0, 0.0), Point::xy(1.0, 1.0), Point::xy(0.0, 1.0)];
        let a = RegionAssignment {
            region_index: 1,
            region_count: 1,
            hull: hull.to_vec(),
            centroid: Point::xy(0.5, 0.5),
            robot_ids: vec![1, 2],
            robot_radii_m: vec![3.0, 1.0],
            robot_bases: vec![Point::xy(0.0, 0.0); 2],
            grid_size_m: 1.0,
            ..RegionAssignment::default()
        };
        // Robot 1 far left: its teammate (within 2R = 6 m) is nearer to all of the square.
        // Robot 3 has no assignment. No trail yet.
        let pos = [v2(-5.0, 0.5), v2(0.5, 0.5), v2(3.0, 3.0)];
        let trails = Trails::new(20.0, TRAIL_EVERY_S);
        let m = swarm_markers(&VizInput { stamp: Time::ZERO, assignments: &[a], positions: &pos, trails: &trails });
        let find = |ns: &str, id: i32| m.markers.iter().find(|k| k.ns == ns && k.id == id).unwrap();
        assert_eq!(find(NS_VORONOI, 1).action, Marker::DELETE);
        assert_eq!(find(NS_VORONOI, 2).action, Marker::ADD);
        assert_eq!(find(NS_VORONOI, 2).points.len(), 5, "the whole square, closed");
        assert_eq!(find(NS_SENSING, 3).action, Marker::DELETE);
        assert_eq!(find(NS_VORONOI, 3).action, Marker::DELETE);
        assert_eq!(find(NS_ROBOTS, 3).color, region_colour(None, 1.0));
        assert_eq!(find(NS_GRIDS, 0).action, Marker::DELETE, "no grid centres");
        for id in 1..=3 {
            assert_eq!(find(NS_TRAJECTORIES, id).action, Marker::DELETE, "one point is no line");
        }
        // Nothing known at all: robots only.
        let m = swarm_markers(&VizInput { stamp: Time::ZERO, assignments: &[], positions: &pos, trails: &trails });
        assert_eq!(m.markers.iter().filter(|k| k.action == Marker::ADD).count(), 3);
    }

    #[test]
    fn trails_keep_the_window_decimated_and_reset_on_restart() {
        let mut t = Trails::new(20.0, 0.25);
        for s in 0..=1500 {
            t.push(s as f64 * 0.02, &[v2(s as f64, 0.0)]);
        }
        // 30 s pushed: kept every 13th step (0.26 s ≥ 0.25 s), the oldest within 20 s of the last.
        let xs: Vec<f64> = t.of(0).map(|p| p.x).collect();
        assert!(xs.windows(2).all(|w| (w[1] - w[0]) * 0.02 >= 0.25 - 1e-9));
        assert!(xs.last().unwrap() * 0.02 >= 30.0 - 0.26);
        assert!(xs[0] * 0.02 >= xs.last().unwrap() * 0.02 - 20.0);
        assert_eq!(t.len(), 77, "⌊20 / 0.26⌋ + 1");
        t.push(1.0, &[v2(0.0, 0.0)]);
        assert_eq!(t.len(), 1, "time went back: cleared");
        t.push(2.0, &[v2(0.0, 0.0), v2(1.0, 1.0)]);
        assert_eq!(t.len(), 1, "new team size: cleared");
        assert_eq!(t.of(1).count(), 1);
    }
}
