//! `swarm allocate`: layer 1 for one scenario, ℓ and start, printed and optionally as JSON.

use crate::experiment::{allocate_start, prepare, record_skeleton};
use crate::record::RobotRecord;
use anyhow::Result;
use coverage_core::config::Config;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::time::Instant;

/// Layer 1's output for one start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AllocationReport {
    pub scenario: String,
    pub regions: usize,
    pub start: usize,
    pub grid_size_m: f64,
    pub region_list: Vec<RegionReport>,
    pub robots: Vec<RobotRecord>,
    pub efficiency_maco: f64,
    pub efficiency_optimum: Option<f64>,
    /// The optimum's allocation (region per robot), when computed.
    pub optimum_region_of_robot: Option<Vec<usize>>,
    /// Wall time of M-ACO and of the exhaustive search, s.
    pub maco_time_s: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionReport {
    pub index: usize,
    /// Grid indices `[ix, iy]` and centres of M^j.
    pub cells: Vec<[i32; 2]>,
    pub centres: Vec<[f64; 2]>,
    pub hull: Vec<[f64; 2]>,
    pub area_m2: f64,
    pub centroid: [f64; 2],
    pub robots: Vec<usize>,
    /// φ^j.
    pub occupancy: f64,
}

/// Runs layer 1 for (scenario, ℓ, start).
pub fn allocation_report(config: &Config, scenario: &str, l: usize, start: usize) -> Result<AllocationReport> {
    if start >= config.start_count() {
        anyhow::bail!("--start {start}: the config has base sets 0..{}", config.start_count());
    }
    let sc = prepare(config, scenario, &[l])?;
    let t0 = Instant::now();
    let (bases, a) = allocate_start(config, &sc, l, start);
    let maco_time_s = t0.elapsed().as_secs_f64();
    let field = config.field();
    // The layer-1 part of a run record: regions with their robots, robots with their distances, φ^j.
    let rec = record_skeleton(config, &sc, l, start, &bases, &a, config.simulation.duration_s);
    let regions = &sc.partitions[&l].partition.regions;
    Ok(AllocationReport {
        scenario: sc.name.clone(),
        regions: l,
        start,
        grid_size_m: field.grid_size,
        region_list: rec
            .region_list
            .into_iter()
            .zip(regions)
            .enumerate()
            .map(|(j, (g, r))| RegionReport {
                index: j,
                cells: r.grids.iter().map(|&k| [sc.targets[k].ix, sc.targets[k].iy]).collect(),
                centres: g.grids.iter().map(|&k| rec.targets[k]).collect(),
                hull: g.hull,
                area_m2: g.area_m2,
                centroid: g.centroid,
                robots: g.robots,
                occupancy: rec.occupancy[j],
            })
            .collect(),
        robots: rec.robots,
        efficiency_maco: a.maco.efficiency,
        efficiency_optimum: a.optimum.as_ref().map(|o| o.efficiency),
        optimum_region_of_robot: a.optimum.as_ref().map(|o| o.region_of_robot.clone()),
        maco_time_s,
    })
}

/// Human-readable text of a report. Robots and regions are numbered from 1 here (as in topic
/// names and figures); the JSON keeps 0-based indices.
pub fn to_text(r: &AllocationReport) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "scenario {}  ℓ = {}  start {}", r.scenario, r.regions, r.start);
    let total: f64 = r.region_list.iter().map(|g| g.area_m2).sum();
    let _ = writeln!(o, "regions (total area {total:.2} m²):");
    for g in &r.region_list {
        let hull: Vec<String> = g.hull.iter().map(|v| format!("({:.2}, {:.2})", v[0], v[1])).collect();
        let _ = writeln!(
            o,
            "  Q{}: {} grids, area {:.2} m², centroid ({:.3}, {:.3}), φ = {:.3}, robots {:?}\n      hull {}",
            g.index + 1,
            g.cells.len(),
            g.area_m2,
            g.centroid[0],
            g.centroid[1],
            g.occupancy,
            g.robots.iter().map(|i| i + 1).collect::<Vec<_>>(),
            hull.join(" ")
        );
    }
    let _ = writeln!(o, "robots:");
    for b in &r.robots {
        let _ = writeln!(
            o,
            "  robot {}: base ({:.3}, {:.3}), R = {:.2} m → Q{}  (‖p − c‖ = {:.3} m, +{:.3} m over the nearest)",
            b.id + 1,
            b.base[0],
            b.base[1],
            b.radius_m,
            b.region + 1,
            b.centroid_distance_m,
            b.deviation_m
        );
    }
    match (r.efficiency_optimum, &r.optimum_region_of_robot) {
        (Some(opt), Some(alloc)) => {
            let _ = writeln!(
                o,
                "ε: M-ACO {:.6}, exhaustive optimum {:.6} (ratio {:.4}; optimum's region per robot {:?})",
                r.efficiency_maco,
                opt,
                r.efficiency_maco / opt,
                alloc.iter().map(|j| j + 1).collect::<Vec<_>>()
            );
        }
        _ => {
            let _ = writeln!(o, "ε: M-ACO {:.6} (optimum not computed: n > 8 or disabled)", r.efficiency_maco);
        }
    }
    let _ = writeln!(o, "allocation took {:.1} ms", r.maco_time_s * 1e3);
    o
}

/// The automatic-ℓ curve and its choice (`allocation.regions: auto`), as `swarm allocate` prints it.
pub fn auto_text(a: &coverage_core::auto_l::AutoChoice) -> String {
    let mut o = String::from("automatic ℓ: J(ℓ) = ΣA(Q^j)/ΣπR² + mean base–centroid distance/√(ΣπR²)\n");
    let _ = writeln!(o, "   ℓ   area term  travel term       J(ℓ)");
    for c in &a.curve {
        let mark = if c.regions == a.chosen { "  ← chosen" } else { "" };
        let _ = writeln!(o, "{:>4}  {:>10.4}  {:>11.4}  {:>9.4}{mark}", c.regions, c.area_term, c.travel_term, c.cost);
    }
    let _ = writeln!(o, "automatic ℓ = {}\n", a.chosen);
    o
}
