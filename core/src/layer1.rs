//! The outcome of layer 1 as one value: everything layer 2 needs to run a scenario start —
//! field, step, density model, controller gains, regions, robots and their allocation.
//!
//! The allocator computes it once ([`crate::experiment::layer1_plan`]); the ROS 2 nodes carry it in
//! their region assignments and rebuild it from them, so density servers and controllers need
//! no config file, and the headless runner and the nodes build density models, robot tasks and
//! run records through the same functions.

use crate::battery::{BatteryConfig, BatteryModel, HomeFlight};
use crate::coverage::{ControllerParams, RobotTask};
use crate::density::{DensityModel, DensityParams};
use crate::geom::{Field, Vec2};
use crate::metrics::{centroid_distances, occupancy_ratios};
use crate::record::{RegionRecord, RobotRecord, RunRecord, Samples, Seeds};
use crate::region::Region;

/// Layer 1 of one scenario start.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer1Plan {
    pub scenario: String,
    /// Base-station set, 0-based.
    pub start: usize,
    /// Version of the allocation (1 for the plan made before deployment).
    pub version: u32,
    pub field: Field,
    pub dt_s: f64,
    /// Steps between two recorded samples.
    pub record_every: u64,
    pub density: DensityParams,
    pub control: ControllerParams,
    /// Batteries and the return rule (`adaptive.battery` when enabled; None: off).
    pub battery: Option<BatteryConfig>,
    pub seeds: Seeds,
    /// Centres of the scenario's targeted grids (index = grid index).
    pub targets: Vec<Vec2>,
    pub regions: Vec<Region>,
    /// Per robot: R_i, base, allocated region.
    pub radii: Vec<f64>,
    pub bases: Vec<Vec2>,
    pub region_of_robot: Vec<usize>,
    /// ε of M-ACO and of the exhaustive optimum (when computed).
    pub efficiency_maco: f64,
    pub efficiency_optimum: Option<f64>,
}

impl Layer1Plan {
    /// The battery model of the plan's robots (None: batteries off): the return rule flies home
    /// with the plan's γ_p and v_max on its step.
    pub fn battery_model(&self) -> Option<BatteryModel> {
        self.battery.clone().map(|cfg| BatteryModel {
            cfg,
            flight: HomeFlight {
                approach_gain_per_s: self.control.approach_gain,
                max_speed_mps: self.control.cbf.max_speed_mps,
                dt_s: self.dt_s,
            },
        })
    }

    /// n.
    pub fn robots(&self) -> usize {
        self.radii.len()
    }

    /// ℓ.
    pub fn l(&self) -> usize {
        self.regions.len()
    }

    /// Robots of region `j`, ascending.
    pub fn robots_of(&self, j: usize) -> Vec<usize> {
        (0..self.robots()).filter(|&i| self.region_of_robot[i] == j).collect()
    }

    /// Region `j`'s grid centres in its grid order.
    pub fn grid_centres(&self, j: usize) -> Vec<Vec2> {
        self.regions[j].grids.iter().map(|&g| self.targets[g]).collect()
    }

    /// φ̂ of region `j` (eq 5) on its raster, as every engine builds it.
    pub fn density_model(&self, j: usize) -> DensityModel {
        DensityModel::for_region(&self.density, &self.regions[j], &self.grid_centres(j), &self.field, self.dt_s)
    }

    /// Robot `i`'s task: its radius, region, hull and centroid.
    pub fn robot_task(&self, i: usize) -> RobotTask {
        let j = self.region_of_robot[i];
        RobotTask {
            robot: i,
            radius: self.radii[i],
            region: j,
            hull: self.regions[j].hull.clone(),
            centroid: self.regions[j].centroid,
        }
    }

    /// The static part of a run record (layer 1 and its metrics); samples, travel, distances
    /// and solver counts are filled by the engine that runs it.
    pub fn record_skeleton(&self, duration_s: f64) -> RunRecord {
        let alloc = &self.region_of_robot;
        let dists = centroid_distances(&self.regions, &self.bases, alloc);
        RunRecord {
            scenario: self.scenario.clone(),
            regions: self.l(),
            start: self.start,
            sweep: Default::default(),
            seeds: self.seeds.clone(),
            dt_s: self.dt_s,
            duration_s,
            targets: self.targets.iter().map(|h| [h.x, h.y]).collect(),
            region_list: self
                .regions
                .iter()
                .enumerate()
                .map(|(j, r)| RegionRecord {
                    grids: r.grids.clone(),
                    hull: r.hull.vertices.clone(),
                    area_m2: r.area,
                    centroid: [r.centroid.x, r.centroid.y],
                    robots: self.robots_of(j),
                })
                .collect(),
            robots: self
                .bases
                .iter()
                .enumerate()
                .map(|(i, b)| RobotRecord {
                    id: i,
                    base: [b.x, b.y],
                    radius_m: self.radii[i],
                    region: alloc[i],
                    centroid_distance_m: dists[i].0,
                    deviation_m: dists[i].1,
                })
                .collect(),
            efficiency_maco: self.efficiency_maco,
            efficiency_optimum: self.efficiency_optimum,
            occupancy: occupancy_ratios(&self.regions, &self.radii, alloc),
            samples: Samples::default(),
            travel_m: Vec::new(),
            min_distance_m: f64::INFINITY,
            qp: Vec::new(),
            engine: "headless".into(),
            wall_time_s: 0.0,
        }
    }
}
