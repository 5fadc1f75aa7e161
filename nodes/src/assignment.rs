//! Layer 1 on the wire: a [`Layer1Plan`] as ℓ `RegionAssignment` samples, and back.
//!
//! The allocator is the only node that runs layer 1; the others rebuild what they need from
//! the assignments: a density server its region's density model, a controller its task and
//! gains, the simulator the whole plan (for its run record). Every value travels as the same
//! `f64`, so the models and records built here equal the allocator's (and the headless run's)
//! bit for bit.

use crate::conv::{id_of, index_of, point, vec2, StepClock, FRAME};
use coverage_core::battery::BatteryConfig;
use coverage_core::cbf::CbfParams;
use coverage_core::coverage::{ControllerParams, RobotTask};
use coverage_core::density::{DensityModel, DensityParams};
use coverage_core::geom::{ConvexPolygon, Field, Vec2};
use coverage_core::layer1::Layer1Plan;
use coverage_core::record::Seeds;
use coverage_core::region::Region;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::std_msgs::Header;

/// The ℓ assignment samples of a plan (1-based region and robot ids), region order.
pub fn assignment_messages(plan: &Layer1Plan, stamp: Time) -> Vec<RegionAssignment> {
    let l = plan.l();
    (0..l)
        .map(|j| {
            let r = &plan.regions[j];
            let robots = plan.robots_of(j);
            RegionAssignment {
                header: Header::new(stamp, FRAME),
                region_index: id_of(j),
                region_count: l as u32,
                hull: r.hull.vertices.iter().map(|v| coverage_msgs::geometry_msgs::Point::xy(v[0], v[1])).collect(),
                centroid: point(r.centroid),
                area_m2: r.area,
                robot_ids: robots.iter().map(|&i| id_of(i)).collect(),
                robot_radii_m: robots.iter().map(|&i| plan.radii[i]).collect(),
                robot_bases: robots.iter().map(|&i| point(plan.bases[i])).collect(),
                grid_centres: plan.grid_centres(j).into_iter().map(point).collect(),
                grid_size_m: plan.field.grid_size,
                maco_efficiency: plan.efficiency_maco,
                optimum_efficiency: plan.efficiency_optimum.unwrap_or(f64::NAN),
                scenario: plan.scenario.clone(),
                start: plan.start as u32,
                plan_version: plan.version,
                robot_count: plan.robots() as u32,
                target_count: plan.targets.len() as u32,
                grid_indices: r.grids.iter().map(|&g| g as u32).collect(),
                field_min: point(plan.field.min),
                field_max: point(plan.field.max),
                dt_s: plan.dt_s,
                record_every_steps: plan.record_every.min(u64::from(u32::MAX)) as u32,
                density_floor: plan.density.floor,
                density_gain: plan.density.gain,
                density_sigma_m: plan.density.sigma_m,
                sensing_rate_per_s: plan.density.sensing_rate_per_s,
                recovery_rate_per_s: plan.density.recovery_rate_per_s,
                resolution_m: plan.density.resolution_m,
                approach_gain_per_s: plan.control.approach_gain,
                collision_distance_m: plan.control.cbf.collision_distance_m,
                barrier_gain: plan.control.cbf.barrier_gain,
                max_speed_mps: plan.control.cbf.max_speed_mps,
                targets_seed: plan.seeds.targets,
                kmeans_seed: plan.seeds.kmeans,
                maco_seed: plan.seeds.maco,
                bases_seed: plan.seeds.bases,
                ..battery_fields(plan.battery.as_ref())
            }
        })
        .collect()
}

/// The battery fields of an assignment (every one 0 when batteries are off).
fn battery_fields(b: Option<&BatteryConfig>) -> RegionAssignment {
    let Some(b) = b else { return RegionAssignment::default() };
    RegionAssignment {
        battery_capacity_wh: b.capacity_wh,
        battery_hover_power_w: b.hover_power_w,
        battery_travel_energy_j_per_m: b.travel_energy_j_per_m,
        battery_reserve_fraction: b.reserve_fraction,
        battery_charge_power_w: b.charge_power_w,
        battery_initial_spread_fraction: b.initial_spread_fraction,
        battery_landing_radius_m: b.landing_radius_m,
        battery_voltage_v: b.voltage_v,
        ..RegionAssignment::default()
    }
}

/// The batteries of an assignment (None: off, `battery_capacity_wh` 0).
pub fn battery_of(a: &RegionAssignment) -> Option<BatteryConfig> {
    (a.battery_capacity_wh != 0.0).then_some(BatteryConfig {
        enabled: true,
        capacity_wh: a.battery_capacity_wh,
        hover_power_w: a.battery_hover_power_w,
        travel_energy_j_per_m: a.battery_travel_energy_j_per_m,
        reserve_fraction: a.battery_reserve_fraction,
        charge_power_w: a.battery_charge_power_w,
        initial_spread_fraction: a.battery_initial_spread_fraction,
        landing_radius_m: a.battery_landing_radius_m,
        voltage_v: a.battery_voltage_v,
    })
}

/// The field of an assignment.
pub fn field_of(a: &RegionAssignment) -> Field {
    Field { min: vec2(&a.field_min), max: vec2(&a.field_max), grid_size: a.grid_size_m }
}

/// The density model parameters (eqs 5, 6) of an assignment.
pub fn density_params_of(a: &RegionAssignment) -> DensityParams {
    DensityParams {
        floor: a.density_floor,
        gain: a.density_gain,
        sigma_m: a.density_sigma_m,
        sensing_rate_per_s: a.sensing_rate_per_s,
        recovery_rate_per_s: a.recovery_rate_per_s,
        resolution_m: a.resolution_m,
    }
}

/// The controller gains of an assignment.
pub fn controller_params_of(a: &RegionAssignment) -> ControllerParams {
    ControllerParams {
        approach_gain: a.approach_gain_per_s,
        cbf: CbfParams {
            collision_distance_m: a.collision_distance_m,
            barrier_gain: a.barrier_gain,
            max_speed_mps: a.max_speed_mps,
        },
    }
}

/// The step clock of an assignment (dt must be a whole number of nanoseconds).
pub fn clock_of(a: &RegionAssignment) -> Result<StepClock, crate::conv::ClockError> {
    StepClock::new(a.dt_s)
}

/// The region of an assignment (grids as indices into the scenario's targets).
pub fn region_of(a: &RegionAssignment) -> Region {
    Region {
        grids: a.grid_indices.iter().map(|&g| g as usize).collect(),
        hull: ConvexPolygon { vertices: a.hull.iter().map(|p| [p.x, p.y]).collect() },
        area: a.area_m2,
        centroid: vec2(&a.centroid),
    }
}

/// φ̂ of the assignment's region on its raster (the model the allocator's config gives).
pub fn density_model_of(a: &RegionAssignment) -> DensityModel {
    let centres: Vec<Vec2> = a.grid_centres.iter().map(vec2).collect();
    DensityModel::for_region(&density_params_of(a), &region_of(a), &centres, &field_of(a), a.dt_s)
}

/// The task of robot id `robot_id` (1-based) from its region's assignment; None if the robot is
/// not in this region.
pub fn task_of(a: &RegionAssignment, robot_id: u32) -> Option<RobotTask> {
    let k = a.robot_ids.iter().position(|&r| r == robot_id)?;
    Some(RobotTask {
        robot: index_of(robot_id)?,
        radius: a.robot_radii_m[k],
        region: index_of(a.region_index)?,
        hull: ConvexPolygon { vertices: a.hull.iter().map(|p| [p.x, p.y]).collect() },
        centroid: vec2(&a.centroid),
    })
}

/// The fields every region's sample of one plan repeats, for comparing samples.
fn plan_key(a: &RegionAssignment) -> RegionAssignment {
    RegionAssignment {
        header: Header::default(),
        region_index: 0,
        hull: Vec::new(),
        centroid: Default::default(),
        area_m2: 0.0,
        robot_ids: Vec::new(),
        robot_radii_m: Vec::new(),
        robot_bases: Vec::new(),
        grid_centres: Vec::new(),
        grid_indices: Vec::new(),
        ..a.clone()
    }
}

/// Equal plan keys (the optimum compared by its bits: NaN when not computed).
fn same_plan(a: &RegionAssignment, b: &RegionAssignment) -> bool {
    let strip = |x: &RegionAssignment| RegionAssignment { optimum_efficiency: 0.0, ..x.clone() };
    a.optimum_efficiency.to_bits() == b.optimum_efficiency.to_bits() && strip(a) == strip(b)
}

/// Why a set of assignment samples is not one plan.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssignmentError {
    #[error("no assignment")]
    Empty,
    #[error("region {region}: its plan fields differ from region {first}'s")]
    PlanDiffers { region: u32, first: u32 },
    #[error("region_index {region} is not in 1..={l}")]
    RegionIndex { region: u32, l: usize },
    #[error("region {0} appears twice")]
    RegionTwice(u32),
    #[error("regions {missing:?} of {l} are missing")]
    RegionsMissing { missing: Vec<usize>, l: usize },
    #[error("robot id {id} is not in 1..={n}")]
    RobotId { id: u32, n: usize },
    #[error("robot {0} is assigned to two regions")]
    RobotTwice(u32),
    #[error("grid index {index} is not below {m}")]
    GridIndex { index: u32, m: usize },
    #[error("grid {0} is in two regions")]
    GridTwice(u32),
    #[error("robot {0} is in no region")]
    RobotUnassigned(usize),
    #[error("grid {0} is in no region")]
    GridUnassigned(usize),
    #[error("{0}")]
    Clock(#[from] crate::conv::ClockError),
}

/// The whole plan from the ℓ samples of one plan version (validated samples, any order):
/// every region once, the plan fields equal in all, every robot in exactly one region, every
/// target in exactly one region.
pub fn plan_from(assignments: &[RegionAssignment]) -> Result<Layer1Plan, AssignmentError> {
    use AssignmentError as E;
    let Some(first) = assignments.first() else { return Err(E::Empty) };
    let l = first.region_count as usize;
    let key = plan_key(first);
    let mut by_region: Vec<Option<&RegionAssignment>> = vec![None; l];
    for a in assignments {
        if !same_plan(&plan_key(a), &key) {
            return Err(E::PlanDiffers { region: a.region_index, first: first.region_index });
        }
        let j = index_of(a.region_index).filter(|&j| j < l).ok_or(E::RegionIndex { region: a.region_index, l })?;
        if by_region[j].replace(a).is_some() {
            return Err(E::RegionTwice(a.region_index));
        }
    }
    let missing: Vec<usize> = (0..l).filter(|&j| by_region[j].is_none()).map(|j| j + 1).collect();
    if !missing.is_empty() {
        return Err(E::RegionsMissing { missing, l });
    }
    let regions_msgs: Vec<&RegionAssignment> = by_region.into_iter().flatten().collect();
    let n = first.robot_count as usize;
    let m = first.target_count as usize;
    let mut radii = vec![f64::NAN; n];
    let mut bases = vec![Vec2::zeros(); n];
    let mut region_of_robot = vec![usize::MAX; n];
    let mut targets = vec![None; m];
    let mut regions = Vec::with_capacity(l);
    for (j, a) in regions_msgs.iter().enumerate() {
        for (k, &id) in a.robot_ids.iter().enumerate() {
            let i = index_of(id).filter(|&i| i < n).ok_or(E::RobotId { id, n })?;
            if region_of_robot[i] != usize::MAX {
                return Err(E::RobotTwice(id));
            }
            region_of_robot[i] = j;
            radii[i] = a.robot_radii_m[k];
            bases[i] = vec2(&a.robot_bases[k]);
        }
        for (&g, c) in a.grid_indices.iter().zip(&a.grid_centres) {
            let slot = targets.get_mut(g as usize).ok_or(E::GridIndex { index: g, m })?;
            if slot.replace(vec2(c)).is_some() {
                return Err(E::GridTwice(g));
            }
        }
        regions.push(region_of(a));
    }
    if let Some(i) = region_of_robot.iter().position(|&j| j == usize::MAX) {
        return Err(E::RobotUnassigned(i + 1));
    }
    let targets: Vec<Vec2> =
        targets.into_iter().enumerate().map(|(g, t)| t.ok_or(E::GridUnassigned(g))).collect::<Result<_, _>>()?;
    Ok(Layer1Plan {
        scenario: first.scenario.clone(),
        start: first.start as usize,
        version: first.plan_version,
        field: field_of(first),
        dt_s: first.dt_s,
        record_every: u64::from(first.record_every_steps),
        density: density_params_of(first),
        control: controller_params_of(first),
        battery: battery_of(first),
        seeds: Seeds {
            targets: first.targets_seed,
            kmeans: first.kmeans_seed,
            maco: first.maco_seed,
            bases: first.bases_seed,
        },
        targets,
        regions,
        radii,
        bases,
        region_of_robot,
        efficiency_maco: first.maco_efficiency,
        efficiency_optimum: (!first.optimum_efficiency.is_nan()).then_some(first.optimum_efficiency),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use coverage_core::config::Config;
    use coverage_core::experiment::prepare;
    use coverage_msgs::Validate;

    fn paper_plan(l: usize) -> (Config, Layer1Plan) {
        let (config, _, plan) = crate::test_support::paper(l, 2);
        (config, plan)
    }

    #[test]
    fn batteries_travel_in_the_assignment() {
        let (_, mut plan) = paper_plan(2);
        assert_eq!(plan.battery, None, "the paper's config has batteries off");
        for m in assignment_messages(&plan, Time::ZERO) {
            assert_eq!(battery_of(&m), None);
            assert_eq!(m.battery_voltage_v, 0.0);
        }
        let b = BatteryConfig { enabled: true, capacity_wh: 0.3, initial_spread_fraction: 0.5, ..Default::default() };
        plan.battery = Some(b.clone());
        let msgs = assignment_messages(&plan, Time::ZERO);
        for m in &msgs {
            assert_eq!(m.validate(), Ok(()));
            assert_eq!(battery_of(m), Some(b.clone()));
        }
        let back = plan_from(&msgs).unwrap();
        assert_eq!(back, plan);
        assert_eq!(back.battery_model().unwrap().cfg, b);
        // A battery field out of range, or set while batteries are off, is refused by name.
        let mut bad = msgs[0].clone();
        bad.battery_reserve_fraction = 1.0;
        assert!(bad.validate().unwrap_err().to_string().contains("battery_reserve_fraction"));
        let mut off = msgs[0].clone();
        off.battery_capacity_wh = 0.0;
        assert!(off.validate().unwrap_err().to_string().contains("battery_hover_power_w"));
        // Regions that disagree on the batteries are not one plan.
        let mut other = msgs.clone();
        other[1].battery_charge_power_w = 41.0;
        assert!(matches!(plan_from(&other), Err(AssignmentError::PlanDiffers { .. })));
    }

    #[test]
    fn the_plan_survives_the_wire_exactly() {
        let (config, plan) = paper_plan(3);
        let msgs = assignment_messages(&plan, Time::ZERO);
        assert_eq!(msgs.len(), 3);
        for m in &msgs {
            assert_eq!(m.validate(), Ok(()));
        }
        let mut shuffled = msgs.clone();
        shuffled.reverse();
        let back = plan_from(&shuffled).unwrap();
        assert_eq!(back, plan);
        assert_eq!(back.record_skeleton(10.0), plan.record_skeleton(10.0));
        // The density model a server builds from its sample is the allocator's, bit for bit.
        let sc = prepare(&config, "clustered-heterogeneous", &[3]).unwrap();
        for (j, m) in msgs.iter().enumerate() {
            let model = density_model_of(m);
            assert_eq!(model.phi_hat, sc.partitions[&3].models[j].phi_hat);
            assert_eq!(model.geom, sc.partitions[&3].models[j].geom);
        }
        for i in 0..plan.robots() {
            let m = &msgs[plan.region_of_robot[i]];
            assert_eq!(task_of(m, id_of(i)), Some(plan.robot_task(i)));
        }
    }

    #[test]
    fn incomplete_or_inconsistent_sets_are_refused() {
        let (_, plan) = paper_plan(3);
        let msgs = assignment_messages(&plan, Time::ZERO);
        assert!(plan_from(&msgs[..2]).unwrap_err().to_string().contains("[3]"));
        let twice = vec![msgs[0].clone(), msgs[0].clone(), msgs[1].clone()];
        assert!(plan_from(&twice).unwrap_err().to_string().contains("twice"));
        let mut other = msgs.clone();
        other[1].barrier_gain = 11.0;
        assert!(plan_from(&other).unwrap_err().to_string().contains("differ"));
        let mut moved = msgs.clone();
        let id = moved[0].robot_ids[0];
        moved[1].robot_ids.push(id);
        moved[1].robot_radii_m.push(1.0);
        moved[1].robot_bases.push(Default::default());
        assert!(plan_from(&moved).unwrap_err().to_string().contains("two regions"));
        assert!(plan_from(&[]).is_err());
    }

    #[test]
    fn task_of_keeps_exact_geometry() {
        let a = RegionAssignment {
            region_index: 2,
            region_count: 3,
            hull: vec![
                coverage_msgs::geometry_msgs::Point::xy(0.1, 0.2),
                coverage_msgs::geometry_msgs::Point::xy(4.0, 0.2),
                coverage_msgs::geometry_msgs::Point::xy(2.0, 3.3),
            ],
            centroid: coverage_msgs::geometry_msgs::Point::xy(2.0333333333333337, 1.2333333333333334),
            robot_ids: vec![2, 5],
            robot_radii_m: vec![2.19, 2.11],
            robot_bases: vec![
                coverage_msgs::geometry_msgs::Point::xy(1.0, 1.0),
                coverage_msgs::geometry_msgs::Point::xy(2.0, 2.0),
            ],
            ..RegionAssignment::default()
        };
        let t = task_of(&a, 5).unwrap();
        assert_eq!((t.robot, t.region, t.radius), (4, 1, 2.11));
        assert_eq!(t.hull.vertices, vec![[0.1, 0.2], [4.0, 0.2], [2.0, 3.3]]);
        assert_eq!(t.centroid, coverage_core::geom::v2(2.0333333333333337, 1.2333333333333334));
        assert!(task_of(&a, 1).is_none());
    }
}
