//! Fig. 8's example run: density maps and trajectories over its first seconds. Above
//! [`crate::experiment`] and [`crate::auto_l`] (ℓ may be `auto`).

use crate::config::Config;
use crate::experiment::{allocate_start, build_world, prepare, ExperimentError};
use crate::steps::{run_steps, StepPlan, Stepper};
use crate::world::World;

/// Data of Fig. 8: density maps and trajectories of one run over its first seconds.
#[derive(Clone, Debug)]
pub struct Fig8Data {
    pub scenario: String,
    pub regions: usize,
    pub field_min: [f64; 2],
    pub field_max: [f64; 2],
    pub grid_size_m: f64,
    pub targets: Vec<[f64; 2]>,
    pub hulls: Vec<Vec<[f64; 2]>>,
    pub centroids: Vec<[f64; 2]>,
    /// Raster geometry of each region.
    pub geoms: Vec<crate::density::RasterGeom>,
    /// φ of every cell of every region at the snapshot times.
    pub snapshots: Vec<(f64, Vec<Vec<f64>>)>,
    /// Positions per robot, every record interval, from t = 0.
    pub trajectories: Vec<Vec<[f64; 2]>>,
    pub radii: Vec<f64>,
    pub robot_region: Vec<usize>,
}

/// Runs Fig. 8's example: the clustered heterogeneous scenario (or the config's last), ℓ from
/// `allocation.regions`, start 0, for 45 s with snapshots at 0, 15, 30 and 45 s.
pub fn fig8_example(config: &Config) -> Result<Option<Fig8Data>, ExperimentError> {
    let Some(sc) = config.scenario("clustered-heterogeneous").or(config.scenarios.last()) else { return Ok(None) };
    let (l, _) = crate::auto_l::resolve(config, &sc.name, 0)?;
    let prepared = prepare(config, &sc.name, &[l])?;
    let (bases, a) = allocate_start(config, &prepared, l, 0);
    let mut w = build_world(config, &prepared, l, &bases, &a);
    let dt = config.simulation.dt_s;
    let snap_every = (15.0 / dt).round() as u64;
    let field = config.field();
    /// Density snapshots every 15 s and the positions at every record.
    struct Snapshots {
        snap_every: u64,
        snapshots: Vec<(f64, Vec<Vec<f64>>)>,
        traj: Vec<Vec<[f64; 2]>>,
    }
    impl Snapshots {
        fn snapshot(&mut self, w: &World) {
            self.snapshots.push((w.time_s(), w.densities().iter().map(|d| d.snapshot()).collect()));
        }
    }
    impl Stepper for Snapshots {
        fn after(&mut self, w: &mut World, k: u64) {
            if k.is_multiple_of(self.snap_every) {
                self.snapshot(w);
            }
        }
        fn record(&mut self, w: &World, k: u64) {
            if k == 0 {
                self.snapshot(w);
            }
            for (i, p) in w.positions().iter().enumerate() {
                self.traj[i].push([p.x, p.y]);
            }
        }
    }
    let mut s = Snapshots { snap_every, snapshots: Vec::new(), traj: vec![Vec::new(); bases.len()] };
    let steps = StepPlan { steps: 3 * snap_every, record_every: config.simulation.record_every() };
    run_steps(&mut w, steps, &mut s);
    let Snapshots { snapshots, traj, .. } = s;
    let pp = &prepared.partitions[&l];
    Ok(Some(Fig8Data {
        scenario: prepared.name.clone(),
        regions: l,
        field_min: [field.min.x, field.min.y],
        field_max: [field.max.x, field.max.y],
        grid_size_m: field.grid_size,
        targets: prepared.targets.iter().map(|c| field.cell_centre(*c)).map(|h| [h.x, h.y]).collect(),
        hulls: pp.partition.regions.iter().map(|r| r.hull.vertices.clone()).collect(),
        centroids: pp.partition.regions.iter().map(|r| [r.centroid.x, r.centroid.y]).collect(),
        geoms: pp.models.iter().map(|m| m.geom).collect(),
        snapshots,
        trajectories: traj,
        radii: prepared.radii.clone(),
        robot_region: a.maco.region_of_robot.clone(),
    }))
}
