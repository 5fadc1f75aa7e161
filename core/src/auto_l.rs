//! Automatic ℓ (`allocation.regions: auto`): the paper leaves ℓ to the user (Section VII).
//!
//! For each candidate ℓ = 1 ..= min(n, m, [`MAX_CANDIDATES`]) the partition (K-means, hulls)
//! and the M-ACO allocation of the start's bases are computed, and
//!
//! J(ℓ) = Σ_j A(Q^j) / Σ_i πR_i²  +  (1/n) Σ_i ‖p_ib − c^{j(i)}‖ / √(Σ_i πR_i²)
//!
//! is the cost: the first term is the area the team must patrol per unit of sensing area (the
//! coverage difficulty of Table 3: hulls of few regions span much untargeted ground), the second
//! the mean distance from a base to its region's centroid in units of the side of a square of
//! the team's sensing area (the travel, and the time the team is not yet monitoring). The ℓ of
//! the smallest J wins (ties: the smaller ℓ).

use crate::config::Config;
use crate::experiment::PreparedScenario;
use crate::world::{assign, partition};
use serde::{Deserialize, Serialize};

pub use crate::config::regions::{regions_serde, AUTO, MAX_CANDIDATES};

/// One point of the curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub regions: usize,
    /// Σ_j A(Q^j) / Σ_i πR_i².
    pub area_term: f64,
    /// Mean base–centroid distance / √(Σ_i πR_i²).
    pub travel_term: f64,
    pub cost: f64,
}

/// The whole curve and the choice.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AutoChoice {
    pub curve: Vec<Candidate>,
    pub chosen: usize,
}

/// The criterion for one scenario and start (see the module docs).
pub fn choose(config: &Config, sc: &PreparedScenario, start: usize) -> AutoChoice {
    let n = sc.radii.len();
    let field = config.field();
    let bases = config.bases(start, n);
    let sense: f64 = sc.radii.iter().map(|r| std::f64::consts::PI * r * r).sum();
    let top = n.min(sc.targets.len()).clamp(1, MAX_CANDIDATES);
    let curve: Vec<Candidate> = (1..=top)
        .map(|l| {
            let p = partition(&field, &sc.targets, l, config.allocation.kmeans_seed);
            let a = assign(&p.regions, &bases, &sc.radii, &config.allocation.maco, false);
            let area: f64 = p.regions.iter().map(|r| r.area).sum();
            let dist: f64 = a
                .maco
                .region_of_robot
                .iter()
                .zip(&bases)
                .map(|(&j, b)| p.regions.get(j).map_or(0.0, |r| (r.centroid - b).norm()))
                .sum::<f64>()
                / n as f64;
            let area_term = area / sense;
            let travel_term = dist / sense.sqrt();
            Candidate { regions: l, area_term, travel_term, cost: area_term + travel_term }
        })
        .collect();
    let chosen =
        curve.iter().min_by(|a, b| a.cost.total_cmp(&b.cost).then(a.regions.cmp(&b.regions))).map_or(1, |c| c.regions);
    AutoChoice { curve, chosen }
}

/// ℓ for a scenario and start: `allocation.regions`, or the criterion's choice when it is
/// `auto` (then with the curve).
pub fn resolve(
    config: &Config,
    scenario: &str,
    start: usize,
) -> Result<(usize, Option<AutoChoice>), crate::experiment::ExperimentError> {
    if config.allocation.regions != AUTO {
        return Ok((config.allocation.regions, None));
    }
    let sc = crate::experiment::prepare(config, scenario, &[])?;
    let c = choose(config, &sc, start);
    Ok((c.chosen, Some(c)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Config {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml");
        let mut c = Config::load(&path).unwrap();
        c.allocation.maco.iterations = 100;
        c
    }

    #[test]
    fn auto_parses_and_round_trips_and_zero_or_words_are_refused() {
        let text =
            std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml"))
                .unwrap()
                .replace("regions: 3 ", "regions: auto ");
        let c = Config::from_yaml(&text).unwrap();
        assert_eq!(c.allocation.regions, AUTO);
        let back = Config::from_yaml(&serde_norway::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
        let e = Config::from_yaml(&text.replace("regions: auto ", "regions: many ")).unwrap_err().to_string();
        assert!(e.contains("allocation.regions") && e.contains("many"), "{e}");
        let e = Config::from_yaml(&text.replace("regions: auto ", "regions: 0 ")).unwrap_err().to_string();
        assert!(e.contains("allocation.regions"), "{e}");
    }

    #[test]
    fn the_curve_is_the_documented_cost_and_the_choice_its_minimum() {
        let c = paper();
        let sc = crate::experiment::prepare(&c, "clustered-heterogeneous", &[1, 4]).unwrap();
        let a = choose(&c, &sc, 0);
        assert_eq!(a.curve.len(), 6);
        let sense: f64 = sc.radii.iter().map(|r| std::f64::consts::PI * r * r).sum();
        // ℓ = 1: one hull; its area over the team's sensing area.
        let hull1 = sc.partitions[&1].partition.regions[0].area;
        assert!((a.curve[0].area_term - hull1 / sense).abs() < 1e-12);
        // Four corner clusters: four hulls cover far less ground than one.
        assert!(a.curve[3].area_term < 0.5 * a.curve[0].area_term);
        for k in &a.curve {
            assert!((k.cost - k.area_term - k.travel_term).abs() < 1e-12 && k.travel_term > 0.0);
        }
        let best = a.curve.iter().map(|k| k.cost).fold(f64::INFINITY, f64::min);
        assert_eq!(a.curve[a.chosen - 1].cost, best);
        let (l, got) = resolve(&c, "clustered-heterogeneous", 0).unwrap();
        assert_eq!((l, got), (3, None), "a fixed ℓ is taken as it is");
    }
}
