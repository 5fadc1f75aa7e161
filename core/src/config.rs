//! Typed scenario configuration (YAML), validated before anything runs.
//!
//! Units are in the field names. [`Config::load`] parses with unknown fields denied and then
//! calls [`Config::validate`], whose errors name the offending field by its dotted path.

pub mod adaptive;
pub mod battery;
pub mod flight;
pub mod regions;

use crate::battery::{BatteryModel, HomeFlight};
use crate::cbf::CbfParams;
use crate::density::{model_maximum, DensityParams};
use crate::error::{check, positive};
use crate::geom::{v2, Field, GridCell, Vec2};
use crate::maco::MacoParams;
use crate::record::SweepValue;
use crate::targets::{clustered_targets, uniform_targets, ClusteredSpec};
use crate::ConfigError;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};
use std::path::Path;

/// The whole scenario file (see `config/paper.yaml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub field: FieldConfig,
    /// Named targeted-grid sets (H^u, H^c, or explicit lists).
    pub target_sets: BTreeMap<String, TargetSetConfig>,
    /// Named robot teams: one sensing radius per robot (Table 1).
    pub robot_sets: BTreeMap<String, RobotSetConfig>,
    pub bases: BasesConfig,
    /// The scenarios to run: a target set and a robot set each.
    pub scenarios: Vec<ScenarioConfig>,
    pub allocation: AllocationConfig,
    pub density: DensityParams,
    pub control: ControlConfig,
    pub simulation: SimulationConfig,
    #[serde(default)]
    pub experiment: ExperimentConfig,
    /// Adaptive layer 1 (online re-allocation); off unless given (the paper's framework).
    #[serde(default, skip_serializing_if = "adaptive::AdaptiveConfig::is_default")]
    pub adaptive: adaptive::AdaptiveConfig,
    /// Flying real vehicles (the Crazyswarm2 bridge); absent for a simulated field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight: Option<flight::FlightConfig>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldConfig {
    /// Lower-left corner of F, `[x, y]`.
    pub min_m: [f64; 2],
    /// Upper-right corner of F.
    pub max_m: [f64; 2],
    /// D_s, the width of one square grid.
    pub grid_size_m: f64,
}

/// Exactly one of `uniform`, `clustered`, `cells`, `centres_m`.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSetConfig {
    /// H^u: `count` grids uniformly at random without replacement.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uniform: Option<UniformSpec>,
    /// H^c: grids clustered toward the four corners.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clustered: Option<ClusteredSpec>,
    /// Explicit grid indices `[ix, iy]` (0-based from the field's lower-left grid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cells: Option<Vec<[i32; 2]>>,
    /// Explicit grid centres in metres; each must be the centre of a field grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centres_m: Option<Vec<[f64; 2]>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UniformSpec {
    pub count: usize,
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSetConfig {
    /// R_i per robot; the team size n is its length.
    pub radii_m: Vec<f64>,
}

/// Base stations p_ib: either `random` sets inside F from a seed, or `explicit` sets.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BasesConfig {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random: Option<RandomBases>,
    /// Explicit sets: `explicit[s][i] = [x, y]` of robot i in start s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub explicit: Option<Vec<Vec<[f64; 2]>>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomBases {
    /// Number of base sets ("starts"); the paper uses 50.
    pub count: usize,
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    pub name: String,
    /// Key into `target_sets`.
    pub targets: String,
    /// Key into `robot_sets`.
    pub robots: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocationConfig {
    /// ℓ, the number of regions for `allocate` and the launch specs; `auto` (stored as
    /// [`regions::AUTO`]) chooses it per scenario and start by [`crate::auto_l`]'s criterion.
    #[serde(with = "regions::regions_serde")]
    pub regions: usize,
    /// Seed of K-means' random initial centroids.
    pub kmeans_seed: u64,
    pub maco: MacoParams,
    /// Also compute the exhaustive optimum of ε when n ≤ 8.
    #[serde(default = "yes")]
    pub exhaustive_optimum: bool,
}

fn yes() -> bool {
    true
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// γ_p of u = γ_p (c^j − p_i) while the robot is outside its region (not in Table 2).
    pub approach_gain_per_s: f64,
    pub cbf: CbfParams,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationConfig {
    /// Integration step (20 ms in the paper).
    pub dt_s: f64,
    /// Run length (120 s in the paper).
    pub duration_s: f64,
    /// How often ζ and positions are recorded (a whole number of steps).
    pub record_interval_s: f64,
}

/// round(duration / dt): the step count of every run ([`crate::steps::StepPlan`]'s).
pub fn step_count(duration_s: f64, dt_s: f64) -> u64 {
    (duration_s / dt_s).round() as u64
}

impl SimulationConfig {
    /// Number of steps in a run.
    pub fn steps(&self) -> u64 {
        step_count(self.duration_s, self.dt_s)
    }
    /// Steps between two records.
    pub fn record_every(&self) -> u64 {
        ((self.record_interval_s / self.dt_s).round() as u64).max(1)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// The ℓ values swept by `swarm experiment`.
    pub regions: Vec<usize>,
    /// Config parameters swept by `swarm experiment`: a dotted path to a numeric field (for
    /// example `density.gain` or `allocation.kmeans_seed`) and its values. Every combination of
    /// the lists (keys in sorted order, the last varying fastest) is one sweep point.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub sweep: BTreeMap<String, Vec<SweepValue>>,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig { regions: (1..=6).collect(), sweep: BTreeMap::new() }
    }
}

/// Most sweep points (combinations) an experiment may have.
pub const MAX_SWEEP_POINTS: usize = 100_000;

/// One combination of the swept values and the config it yields (whose own sweep is empty).
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPoint {
    pub values: BTreeMap<String, SweepValue>,
    pub config: Config,
}

impl SweepPoint {
    /// `density.gain=0.3,allocation.kmeans_seed=5`; empty without a sweep.
    pub fn label(&self) -> String {
        self.values.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(",")
    }
}

/// The leaf at a dotted path of a serialized config (map keys, or indices into lists).
fn leaf_mut<'v>(v: &'v mut serde_norway::Value, path: &str) -> Option<&'v mut serde_norway::Value> {
    let mut cur = v;
    for seg in path.split('.') {
        cur = match cur {
            serde_norway::Value::Mapping(m) => m.get_mut(seg)?,
            serde_norway::Value::Sequence(s) => s.get_mut(seg.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// Why a config with a sweep's values applied is not a config.
#[derive(Debug, thiserror::Error)]
pub enum SweepValueError {
    #[error("{path}: no such field in the config")]
    NoField { path: String },
    #[error("{path}: not a numeric field of the config")]
    NotNumeric { path: String },
    #[error("{path}: {value}: this field takes an integer")]
    NotInteger { path: String, value: f64 },
    /// The config did not survive serializing, setting the values and reading it back.
    #[error(transparent)]
    Yaml(#[from] serde_norway::Error),
    /// The config with the values is not valid.
    #[error(transparent)]
    Invalid(#[from] ConfigError),
}

/// Sets the numeric leaf at `path` of a serialized config to `value`.
fn set_leaf(v: &mut serde_norway::Value, path: &str, value: SweepValue) -> Result<(), SweepValueError> {
    let leaf = leaf_mut(v, path).ok_or_else(|| SweepValueError::NoField { path: path.into() })?;
    let serde_norway::Value::Number(old) = leaf else {
        return Err(SweepValueError::NotNumeric { path: path.into() });
    };
    *leaf = match (old.is_f64(), value) {
        (true, v) => serde_norway::Value::from(v.as_f64()),
        (false, SweepValue::Int(i)) => serde_norway::Value::from(i),
        (false, SweepValue::Float(x)) => return Err(SweepValueError::NotInteger { path: path.into(), value: x }),
    };
    Ok(())
}

impl Config {
    /// `adaptive.battery` with the config's γ_p, v_max and dt.
    pub fn battery_model(&self) -> BatteryModel {
        BatteryModel {
            cfg: self.adaptive.battery.clone(),
            flight: HomeFlight {
                approach_gain_per_s: self.control.approach_gain_per_s,
                max_speed_mps: self.control.cbf.max_speed_mps,
                dt_s: self.simulation.dt_s,
            },
        }
    }
}

impl Config {
    /// This config with `values` applied (and no sweep of its own), validated.
    fn with_values(&self, values: &BTreeMap<String, SweepValue>) -> Result<Config, SweepValueError> {
        let mut base = self.clone();
        base.experiment.sweep.clear();
        if values.is_empty() {
            return Ok(base);
        }
        let mut v = serde_norway::to_value(&base)?;
        for (path, value) in values {
            set_leaf(&mut v, path, *value)?;
        }
        let c: Config = serde_norway::from_value(v)?;
        c.validate()?;
        Ok(c)
    }

    /// Number of sweep points (1 without a sweep).
    pub fn sweep_len(&self) -> usize {
        self.experiment.sweep.values().map(Vec::len).product()
    }

    /// Every sweep point in order (one, this config, without a sweep).
    pub fn sweep_points(&self) -> Result<Vec<SweepPoint>, ConfigError> {
        let keys: Vec<&String> = self.experiment.sweep.keys().collect();
        let lists: Vec<&Vec<SweepValue>> = self.experiment.sweep.values().collect();
        let mut points = Vec::with_capacity(self.sweep_len());
        let mut idx = vec![0usize; keys.len()];
        loop {
            let values: BTreeMap<String, SweepValue> =
                keys.iter().zip(&lists).zip(&idx).map(|((k, l), &i)| ((*k).clone(), l[i])).collect();
            let config = self.with_values(&values).map_err(|e| {
                let label = SweepPoint { values: values.clone(), config: self.clone() }.label();
                ConfigError::new("experiment.sweep", format!("the combination {label}: {e}"))
            })?;
            points.push(SweepPoint { values, config });
            // Odometer: the last key varies fastest.
            let mut k = keys.len();
            loop {
                if k == 0 {
                    return Ok(points);
                }
                k -= 1;
                idx[k] += 1;
                if idx[k] < lists[k].len() {
                    break;
                }
                idx[k] = 0;
            }
        }
    }

    /// `experiment.sweep`: paths, types and each value on its own (combinations are checked by
    /// [`Config::sweep_points`]).
    fn validate_sweep(&self) -> Result<(), ConfigError> {
        let mut base = self.clone();
        base.experiment.sweep.clear();
        let mut tree =
            serde_norway::to_value(&base).map_err(|e| ConfigError::new("experiment.sweep", e.to_string()))?;
        let mut points: usize = 1;
        for (path, values) in &self.experiment.sweep {
            let p = format!("experiment.sweep.{path}");
            check(!values.is_empty(), &p, "at least one value is needed")?;
            check(
                !(path == "experiment" || path.starts_with("experiment.")),
                &p,
                "the experiment section itself cannot be swept",
            )?;
            match leaf_mut(&mut tree, path) {
                Some(serde_norway::Value::Number(_)) => {}
                Some(_) => return Err(ConfigError::new(&p, format!("'{path}' is not a numeric field of the config"))),
                None => return Err(ConfigError::new(&p, format!("the config has no field '{path}'"))),
            }
            points = points.saturating_mul(values.len());
            check(
                points <= MAX_SWEEP_POINTS,
                "experiment.sweep",
                format!("more than {MAX_SWEEP_POINTS} combinations"),
            )?;
            for (i, v) in values.iter().enumerate() {
                check(v.as_f64().is_finite(), format!("{p}[{i}]"), format!("must be a finite number, got {v}"))?;
                check(!values[..i].contains(v), format!("{p}[{i}]"), format!("duplicate value {v}"))?;
                let one = BTreeMap::from([(path.clone(), *v)]);
                self.with_values(&one).map_err(|e| ConfigError::new(format!("{p}[{i}]"), e.to_string()))?;
            }
        }
        Ok(())
    }
}

/// A scenario resolved to concrete inputs.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedScenario {
    pub name: String,
    pub targets: Vec<GridCell>,
    pub radii: Vec<f64>,
}

/// Upper bounds on what a config or a command line may ask for. [`Config::validate`] estimates
/// the memory and work an input implies from these before anything is allocated; each bound is
/// far above the paper's values (listed in docs/limits.md).
pub mod limits {
    /// Size of a config file.
    pub const MAX_CONFIG_BYTES: usize = 16 << 20;
    /// Nesting of YAML collections (block and flow levels together).
    pub const MAX_YAML_DEPTH: usize = 64;
    /// Grids of the field, nx · ny (paper: 400).
    pub const MAX_GRIDS: f64 = 1e6;
    /// Raster cells of the whole field at `density.resolution_m` (paper: 25 600).
    pub const MAX_RASTER_CELLS: f64 = 4e6;
    /// Gaussian terms evaluated to build a density model: (raster cells + 81 m) × the targets
    /// within the cutoff 9σ of a point (paper: ≈ 2.1e6).
    pub const MAX_DENSITY_TERMS: f64 = 1e9;
    /// Named target sets, robot sets and scenarios, each (paper: 2, 2, 3).
    pub const MAX_NAMED: usize = 100;
    /// Robots in a robot set, n (paper: 6).
    pub const MAX_ROBOTS: usize = 1000;
    /// M-ACO ants per iteration, N (paper: 10).
    pub const MAX_ANTS: usize = 100_000;
    /// M-ACO iterations, M (paper: 1000).
    pub const MAX_ITERATIONS: usize = 1_000_000;
    /// M-ACO work of one allocation, ants × iterations × n × ℓ (paper: 3.6e5 at ℓ = 6).
    pub const MAX_MACO_WORK: f64 = 1e9;
    /// Base-station sets ("starts") (paper: 50).
    pub const MAX_BASE_SETS: usize = 100_000;
    /// Base stations, sets × robots (paper: 300).
    pub const MAX_BASES: f64 = 1e7;
    /// Steps of one run, duration / dt (paper: 6000).
    pub const MAX_STEPS: f64 = 1e7;
    /// Robot-steps of one run, steps × n (paper: 36 000).
    pub const MAX_ROBOT_STEPS: f64 = 1e9;
    /// Runs of `swarm experiment`, scenarios × ℓ values × starts (paper: 900).
    pub const MAX_RUNS: f64 = 1e6;
    /// Values of an ℓ list (`experiment.regions`, `--regions`) (paper: 6).
    pub const MAX_REGION_VALUES: usize = 1000;
}

/// `est ≤ max`, else an error on `field` naming what was estimated, the estimate and the limit.
pub fn within_limit(field: impl Into<String>, what: &str, est: f64, max: f64) -> Result<(), ConfigError> {
    check(est <= max, field, format!("{what} is {est:.3e}, above the limit {max:.0e} (see docs/limits.md)"))
}

/// The run length `duration_s / dt_s` within [`limits::MAX_STEPS`] and, with `robots`, within
/// [`limits::MAX_ROBOT_STEPS`]; `field` names the value (a config field or a flag).
pub fn check_run_length(field: &str, duration_s: f64, dt_s: f64, robots: usize) -> Result<(), ConfigError> {
    let steps = duration_s / dt_s;
    within_limit(field, "the number of steps (duration / dt)", steps, limits::MAX_STEPS)?;
    within_limit(field, "the robot-steps of a run (steps × robots)", steps * robots as f64, limits::MAX_ROBOT_STEPS)
}

/// Reading or validating a config failed. Each variant's message is complete (it holds the
/// reason), so printing an error chain shows the reason once.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read {path}: {error}")]
    Io { path: String, error: std::io::Error },
    /// Not UTF-8, too large or too deeply nested to parse.
    #[error("{path}: {reason}")]
    Input { path: String, reason: String },
    #[error("{path}: {error}")]
    Parse { path: String, error: serde_norway::Error },
    #[error("{path}: invalid config: {error}")]
    Invalid { path: String, error: ConfigError },
}

impl LoadError {
    fn at(self, p: &str) -> LoadError {
        let path = p.to_owned();
        match self {
            LoadError::Io { error, .. } => LoadError::Io { path, error },
            LoadError::Input { reason, .. } => LoadError::Input { path, reason },
            LoadError::Parse { error, .. } => LoadError::Parse { path, error },
            LoadError::Invalid { error, .. } => LoadError::Invalid { path, error },
        }
    }
}

impl Config {
    /// Reads (at most [`limits::MAX_CONFIG_BYTES`]), parses (unknown fields rejected) and
    /// validates a YAML file.
    pub fn load(path: &Path) -> Result<Config, LoadError> {
        use std::io::Read as _;
        let p = path.display().to_string();
        let io = |error| LoadError::Io { path: p.clone(), error };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|f| f.take(limits::MAX_CONFIG_BYTES as u64 + 1).read_to_end(&mut bytes))
            .map_err(io)?;
        Config::from_bytes(&bytes).map_err(|e| e.at(&p))
    }

    /// Checks size and encoding (the error gives the line, column and byte offset of the first
    /// byte that is not UTF-8), then parses and validates.
    pub fn from_bytes(bytes: &[u8]) -> Result<Config, LoadError> {
        let input = |reason| LoadError::Input { path: "<text>".into(), reason };
        if bytes.len() > limits::MAX_CONFIG_BYTES {
            return Err(input(format!(
                "larger than the limit of {} bytes (see docs/limits.md)",
                limits::MAX_CONFIG_BYTES
            )));
        }
        let text = std::str::from_utf8(bytes).map_err(|e| {
            let at = e.valid_up_to();
            let (line, col) = line_col(&bytes[..at]);
            input(format!(
                "not UTF-8: invalid byte 0x{:02x} at line {line}, column {col} (byte offset {at})",
                bytes[at]
            ))
        })?;
        Config::from_yaml(text)
    }

    /// Parses and validates YAML text (nesting deeper than [`limits::MAX_YAML_DEPTH`] rejected
    /// before parsing).
    pub fn from_yaml(text: &str) -> Result<Config, LoadError> {
        if text.len() > limits::MAX_CONFIG_BYTES {
            return Err(LoadError::Input {
                path: "<text>".into(),
                reason: format!("larger than the limit of {} bytes (see docs/limits.md)", limits::MAX_CONFIG_BYTES),
            });
        }
        if let Some((line, col)) = yaml_too_deep(text, limits::MAX_YAML_DEPTH) {
            return Err(LoadError::Input {
                path: "<text>".into(),
                reason: format!(
                    "YAML nesting depth exceeds the limit of {} at line {line}, column {col} (see docs/limits.md)",
                    limits::MAX_YAML_DEPTH
                ),
            });
        }
        let c: Config =
            serde_norway::from_str(text).map_err(|error| LoadError::Parse { path: "<text>".into(), error })?;
        c.validate().map_err(|error| LoadError::Invalid { path: "<text>".into(), error })?;
        Ok(c)
    }

    /// The field F.
    pub fn field(&self) -> Field {
        Field {
            min: v2(self.field.min_m[0], self.field.min_m[1]),
            max: v2(self.field.max_m[0], self.field.max_m[1]),
            grid_size: self.field.grid_size_m,
        }
    }

    /// Looks a scenario up by name.
    pub fn scenario(&self, name: &str) -> Option<&ScenarioConfig> {
        self.scenarios.iter().find(|s| s.name == name)
    }

    /// The targeted grids of a target set (generated or explicit). Call after `validate`.
    pub fn targets(&self, set: &str) -> Result<Vec<GridCell>, ConfigError> {
        let field = self.field();
        let t = self
            .target_sets
            .get(set)
            .ok_or_else(|| ConfigError::new("target_sets", format!("no target set named '{set}'")))?;
        Ok(if let Some(u) = &t.uniform {
            uniform_targets(&field, u.count, u.seed)
        } else if let Some(c) = &t.clustered {
            clustered_targets(&field, c)
        } else if let Some(cells) = &t.cells {
            cells.iter().map(|c| GridCell { ix: c[0], iy: c[1] }).collect()
        } else if let Some(centres) = &t.centres_m {
            centres.iter().map(|c| centre_to_cell(&field, *c).expect("validated")).collect()
        } else {
            Vec::new()
        })
    }

    /// Resolves a scenario to its grids and radii.
    pub fn resolve(&self, scenario: &ScenarioConfig) -> Result<ResolvedScenario, ConfigError> {
        let radii = self
            .robot_sets
            .get(&scenario.robots)
            .ok_or_else(|| ConfigError::new("scenarios", format!("no robot set named '{}'", scenario.robots)))?
            .radii_m
            .clone();
        Ok(ResolvedScenario { name: scenario.name.clone(), targets: self.targets(&scenario.targets)?, radii })
    }

    /// Number of base sets (starts) available.
    pub fn start_count(&self) -> usize {
        if let Some(r) = &self.bases.random {
            r.count
        } else {
            self.bases.explicit.as_ref().map_or(0, |e| e.len())
        }
    }

    /// Base stations of `n` robots for start `s`: uniform in F from `(seed, stream s)`, or explicit.
    pub fn bases(&self, start: usize, n: usize) -> Vec<Vec2> {
        if let Some(r) = &self.bases.random {
            random_bases(&self.field(), r.seed, start, n)
        } else {
            let e = self.bases.explicit.as_ref().expect("validated: one of random/explicit");
            e[start].iter().take(n).map(|b| v2(b[0], b[1])).collect()
        }
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let f = &self.field;
        for (i, v) in f.min_m.iter().chain(f.max_m.iter()).enumerate() {
            let name = if i < 2 { format!("field.min_m[{i}]") } else { format!("field.max_m[{}]", i - 2) };
            check(v.is_finite(), name, format!("must be a finite number, got {v}"))?;
        }
        positive(f.grid_size_m, "field.grid_size_m")?;
        for a in 0..2 {
            let side = f.max_m[a] - f.min_m[a];
            check(side > 0.0, format!("field.max_m[{a}]"), format!("must exceed field.min_m[{a}] ({})", f.min_m[a]))?;
            let cells = side / f.grid_size_m;
            check(
                (cells - cells.round()).abs() < 1e-9 && cells.round() <= 1e6,
                format!("field.max_m[{a}]"),
                format!("the side {side} m is not a whole number (≤ 1e6) of grid_size_m {}", f.grid_size_m),
            )?;
        }
        let field = self.field();
        let (nx, ny) = field.grid_dims();
        let grids = nx as f64 * ny as f64;
        within_limit("field.max_m", &format!("the number of grids ({nx} × {ny})"), grids, limits::MAX_GRIDS)?;
        for (name, len) in [
            ("target_sets", self.target_sets.len()),
            ("robot_sets", self.robot_sets.len()),
            ("scenarios", self.scenarios.len()),
        ] {
            within_limit(name, "the number of entries", len as f64, limits::MAX_NAMED as f64)?;
        }

        check(!self.target_sets.is_empty(), "target_sets", "at least one target set is needed")?;
        for (name, t) in &self.target_sets {
            self.validate_target_set(&field, name, t)?;
        }
        check(!self.robot_sets.is_empty(), "robot_sets", "at least one robot set is needed")?;
        for (name, r) in &self.robot_sets {
            let p = format!("robot_sets.{name}.radii_m");
            check(!r.radii_m.is_empty(), &p, "at least one robot is needed")?;
            within_limit(&p, "the number of robots", r.radii_m.len() as f64, limits::MAX_ROBOTS as f64)?;
            for (i, &rad) in r.radii_m.iter().enumerate() {
                positive(rad, &format!("{p}[{i}]"))?;
            }
        }

        let n_max = self.robot_sets.values().map(|r| r.radii_m.len()).max().unwrap_or(0);
        let sets = self.start_count() as f64;
        let bases_field = if self.bases.random.is_some() { "bases.random.count" } else { "bases.explicit" };
        within_limit(bases_field, "the number of base sets", sets, limits::MAX_BASE_SETS as f64)?;
        within_limit(bases_field, "the number of bases (sets × robots)", sets * n_max as f64, limits::MAX_BASES)?;
        match (&self.bases.random, &self.bases.explicit) {
            (Some(r), None) => check(r.count >= 1, "bases.random.count", "must be >= 1")?,
            (None, Some(e)) => {
                check(!e.is_empty(), "bases.explicit", "at least one base set is needed")?;
                for (s, set) in e.iter().enumerate() {
                    for (i, b) in set.iter().enumerate() {
                        let p = format!("bases.explicit[{s}][{i}]");
                        check(b[0].is_finite() && b[1].is_finite(), &p, "must be finite")?;
                        check(field.contains(v2(b[0], b[1])), &p, format!("{b:?} lies outside the field"))?;
                    }
                }
            }
            _ => return Err(ConfigError::new("bases", "give exactly one of 'random' or 'explicit'")),
        }

        check(!self.scenarios.is_empty(), "scenarios", "at least one scenario is needed")?;
        let mut names = HashSet::new();
        let mut max_l = usize::MAX;
        for (k, s) in self.scenarios.iter().enumerate() {
            let p = format!("scenarios[{k}]");
            check(!s.name.trim().is_empty(), format!("{p}.name"), "must not be empty")?;
            check(
                s.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'),
                format!("{p}.name"),
                format!("'{}' may only hold letters, digits, '-' and '_'", s.name),
            )?;
            check(names.insert(&s.name), format!("{p}.name"), format!("duplicate scenario name '{}'", s.name))?;
            let t = self.target_sets.get(&s.targets).ok_or_else(|| {
                ConfigError::new(format!("{p}.targets"), format!("no target set named '{}'", s.targets))
            })?;
            let r = self
                .robot_sets
                .get(&s.robots)
                .ok_or_else(|| ConfigError::new(format!("{p}.robots"), format!("no robot set named '{}'", s.robots)))?;
            let n = r.radii_m.len();
            let m = target_count(t);
            max_l = max_l.min(n).min(m);
            if let Some(e) = &self.bases.explicit {
                for (si, set) in e.iter().enumerate() {
                    check(
                        set.len() == n,
                        format!("bases.explicit[{si}]"),
                        format!("has {} bases but scenario '{}' has {n} robots", set.len(), s.name),
                    )?;
                }
            }
        }

        let a = &self.allocation;
        check(
            a.regions == regions::AUTO || a.regions <= max_l,
            "allocation.regions",
            format!("ℓ = {} must satisfy 1 ≤ ℓ ≤ min(n robots, m grids) = {max_l} for every scenario", a.regions),
        )?;
        a.maco.validate("allocation.maco")?;
        within_limit(
            "experiment.regions",
            "the number of ℓ values",
            self.experiment.regions.len() as f64,
            limits::MAX_REGION_VALUES as f64,
        )?;
        within_limit(
            "experiment.regions",
            "the runs of swarm experiment (scenarios × ℓ values × starts)",
            self.scenarios.len() as f64 * self.experiment.regions.len() as f64 * sets,
            limits::MAX_RUNS,
        )?;
        let m = &a.maco;
        within_limit("allocation.maco.ants", "N", m.ants as f64, limits::MAX_ANTS as f64)?;
        within_limit("allocation.maco.iterations", "M", m.iterations as f64, limits::MAX_ITERATIONS as f64)?;
        let auto_max = if a.regions == regions::AUTO { max_l.min(regions::MAX_CANDIDATES) } else { 1 };
        let l_max = self.experiment.regions.iter().copied().chain([a.regions, auto_max]).max().unwrap_or(1);
        within_limit(
            "allocation.maco",
            &format!("the M-ACO work ants × iterations × n × ℓ (n = {n_max}, ℓ = {l_max})"),
            m.ants as f64 * m.iterations as f64 * n_max as f64 * l_max as f64,
            limits::MAX_MACO_WORK,
        )?;
        for (i, &l) in self.experiment.regions.iter().enumerate() {
            check(
                l >= 1 && l <= max_l,
                format!("experiment.regions[{i}]"),
                format!("ℓ = {l} must satisfy 1 ≤ ℓ ≤ {max_l} (robots and grids of every scenario)"),
            )?;
        }
        check(!self.experiment.regions.is_empty(), "experiment.regions", "at least one ℓ is needed")?;
        if !self.experiment.sweep.is_empty() {
            // The swept values are applied to a config that is otherwise valid: check the rest first.
            let mut rest = self.clone();
            rest.experiment.sweep.clear();
            rest.validate()?;
            return self.validate_sweep();
        }

        self.density.validate("density")?;
        if let Some(fl) = &self.flight {
            fl.validate("flight")?;
        }
        let res_ratio = f.grid_size_m / self.density.resolution_m;
        check(
            (res_ratio - res_ratio.round()).abs() < 1e-9 && res_ratio.round() >= 1.0,
            "density.resolution_m",
            format!(
                "must divide field.grid_size_m ({}) into a whole number of cells, got {}",
                f.grid_size_m, self.density.resolution_m
            ),
        )?;
        let res = self.density.resolution_m;
        let raster = ((f.max_m[0] - f.min_m[0]) / res).ceil() * ((f.max_m[1] - f.min_m[1]) / res).ceil();
        within_limit("density.resolution_m", "the raster cells of the field", raster, limits::MAX_RASTER_CELLS)?;
        let reach = 2.0 * (self.density.cutoff_m() / f.grid_size_m).ceil() + 3.0;
        for (name, t) in &self.target_sets {
            let m = target_count(t) as f64;
            within_limit(
                "density.sigma_m",
                &format!(
                    "the Gaussian terms of target set '{name}''s density model ((raster + 81 m) × targets in reach)"
                ),
                (raster + 81.0 * m) * m.min(reach * reach),
                limits::MAX_DENSITY_TERMS,
            )?;
        }
        for name in self.target_sets.keys() {
            let cells = self.targets(name)?;
            let centres: Vec<Vec2> = cells.iter().map(|c| field.cell_centre(*c)).collect();
            let max = model_maximum(&self.density, &centres, f.grid_size_m);
            check(
                max <= 1.0,
                "density.gain",
                format!(
                    "the density model c_f + k·Σφ_i reaches {max:.6} > 1 on target set '{name}' \
                     (lower density.gain or density.floor, or narrow density.sigma_m)"
                ),
            )?;
        }

        positive(self.control.approach_gain_per_s, "control.approach_gain_per_s")?;
        self.adaptive.validate("adaptive")?;
        self.control.cbf.validate("control.cbf")?;
        if self.adaptive.battery.enabled {
            // A full battery must bring a robot home from the field's far corner with the reserve.
            let m = self.battery_model();
            let diag = (v2(f.max_m[0], f.max_m[1]) - v2(f.min_m[0], f.min_m[1])).norm();
            let need = m.return_threshold_j(diag);
            check(
                need < m.cfg.capacity_j(),
                "adaptive.battery.capacity_wh",
                format!(
                    "a full battery ({:.0} J) cannot fly home across the field's diagonal ({diag:.1} m) with the \
                     reserve: {need:.0} J needed",
                    m.cfg.capacity_j()
                ),
            )?;
        }

        let s = &self.simulation;
        positive(s.dt_s, "simulation.dt_s")?;
        positive(s.duration_s, "simulation.duration_s")?;
        check(s.duration_s >= s.dt_s, "simulation.duration_s", "must be at least one step (dt_s)")?;
        check_run_length("simulation.duration_s", s.duration_s, s.dt_s, n_max)?;
        positive(s.record_interval_s, "simulation.record_interval_s")?;
        let every = s.record_interval_s / s.dt_s;
        check(
            every >= 1.0 - 1e-9 && (every - every.round()).abs() < 1e-6,
            "simulation.record_interval_s",
            format!("must be a whole number of steps of dt_s ({}), got {}", s.dt_s, s.record_interval_s),
        )?;
        Ok(())
    }

    fn validate_target_set(&self, field: &Field, name: &str, t: &TargetSetConfig) -> Result<(), ConfigError> {
        let p = format!("target_sets.{name}");
        let given = [t.uniform.is_some(), t.clustered.is_some(), t.cells.is_some(), t.centres_m.is_some()]
            .iter()
            .filter(|b| **b)
            .count();
        check(given == 1, &p, "give exactly one of 'uniform', 'clustered', 'cells', 'centres_m'")?;
        let (nx, ny) = field.grid_dims();
        let total = nx as usize * ny as usize;
        if let Some(u) = &t.uniform {
            check(u.count >= 1, format!("{p}.uniform.count"), "must be >= 1")?;
            check(
                u.count <= total,
                format!("{p}.uniform.count"),
                format!("{} exceeds the field's {total} grids", u.count),
            )?;
        }
        if let Some(c) = &t.clustered {
            c.validate(field, &format!("{p}.clustered"))?;
        }
        let mut seen = HashSet::new();
        if let Some(cells) = &t.cells {
            check(!cells.is_empty(), format!("{p}.cells"), "at least one grid is needed")?;
            for (i, c) in cells.iter().enumerate() {
                let g = GridCell { ix: c[0], iy: c[1] };
                check(
                    field.contains_cell(g),
                    format!("{p}.cells[{i}]"),
                    format!("{c:?} lies outside the field's {nx}×{ny} grids"),
                )?;
                check(seen.insert(g), format!("{p}.cells[{i}]"), format!("duplicate grid {c:?}"))?;
            }
        }
        if let Some(centres) = &t.centres_m {
            check(!centres.is_empty(), format!("{p}.centres_m"), "at least one grid is needed")?;
            for (i, c) in centres.iter().enumerate() {
                let q = format!("{p}.centres_m[{i}]");
                check(c[0].is_finite() && c[1].is_finite(), &q, "must be finite")?;
                let g = centre_to_cell(field, *c).map_err(|r| ConfigError::new(&q, r.to_string()))?;
                check(seen.insert(g), &q, format!("duplicate grid {c:?}"))?;
            }
        }
        Ok(())
    }
}

fn target_count(t: &TargetSetConfig) -> usize {
    if let Some(u) = &t.uniform {
        u.count
    } else if let Some(c) = &t.clustered {
        c.count
    } else if let Some(c) = &t.cells {
        c.len()
    } else {
        t.centres_m.as_ref().map_or(0, |c| c.len())
    }
}

/// Why a point in metres is not the centre of a grid of the field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CentreError {
    #[error("{centre:?} is not the centre of a grid of width {grid_size}")]
    OffGrid { centre: [f64; 2], grid_size: f64 },
    #[error("{centre:?} lies outside the field")]
    OutsideField { centre: [f64; 2] },
}

/// Maps a grid centre in metres to its grid, or says why it is not one.
fn centre_to_cell(field: &Field, c: [f64; 2]) -> Result<GridCell, CentreError> {
    let fx = (c[0] - field.min.x) / field.grid_size - 0.5;
    let fy = (c[1] - field.min.y) / field.grid_size - 0.5;
    if (fx - fx.round()).abs() > 1e-6 || (fy - fy.round()).abs() > 1e-6 {
        return Err(CentreError::OffGrid { centre: c, grid_size: field.grid_size });
    }
    let g = GridCell { ix: fx.round() as i32, iy: fy.round() as i32 };
    if !field.contains_cell(g) {
        return Err(CentreError::OutsideField { centre: c });
    }
    Ok(g)
}

/// `n` base stations uniform in F for start `start` of `seed`.
pub fn random_bases(field: &Field, seed: u64, start: usize, n: usize) -> Vec<Vec2> {
    use rand::Rng;
    let mut r = crate::rng::rng(seed, 1_000 + start as u64);
    (0..n)
        .map(|_| {
            v2(
                field.min.x + r.random::<f64>() * (field.max.x - field.min.x),
                field.min.y + r.random::<f64>() * (field.max.y - field.min.y),
            )
        })
        .collect()
}

/// 1-based line and column (in characters) just after `before`.
fn line_col(before: &[u8]) -> (usize, usize) {
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let start = before.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let col = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
    (line, col)
}

/// The position (line, column, 1-based) where YAML collections nest deeper than `max`, if they do.
///
/// A linear pre-scan, so deep input is rejected before the parser (whose simple-key bookkeeping
/// is quadratic in the flow depth) sees it. It counts block levels by indentation (and compact
/// `- - x` sequences) and flow levels by `[`/`{` outside quotes and comments; block scalars are
/// scanned like plain text, which can only over-count.
fn yaml_too_deep(text: &str, max: usize) -> Option<(usize, usize)> {
    let mut indents: Vec<usize> = Vec::new();
    let mut flow = 0usize;
    let mut quote: Option<char> = None;
    for (li, line) in text.lines().enumerate() {
        let mut compact = 0;
        if flow == 0 && quote.is_none() {
            let body = line.trim_start_matches(' ');
            if body.is_empty() || body.starts_with('#') {
                continue;
            }
            let indent = line.len() - body.len();
            while indents.last().is_some_and(|&i| i >= indent) {
                indents.pop();
            }
            indents.push(indent);
            let mut rest = body;
            while let Some(r) = rest.strip_prefix("- ").or_else(|| rest.strip_prefix("? ")) {
                compact += 1;
                rest = r.trim_start_matches(' ');
            }
            if indents.len() + compact > max {
                return Some((li + 1, indent + 1));
            }
        }
        // The last character that was not a space: a quote opens a quoted scalar only where a
        // token starts (line start, after `:`, `,`, `[`, `{`, `-`, `?`), as in YAML.
        let mut prev: Option<char> = None;
        let mut last: Option<char> = None;
        let mut chars = line.chars().enumerate().peekable();
        while let Some((ci, ch)) = chars.next() {
            match quote {
                Some('"') if ch == '\\' => {
                    chars.next();
                }
                Some('\'') if ch == '\'' && chars.peek().is_some_and(|(_, c)| *c == '\'') => {
                    chars.next();
                }
                Some(q) if ch == q => quote = None,
                Some(_) => {}
                None => match ch {
                    '\'' | '"' if prev.is_none_or(|p| matches!(p, ':' | ',' | '[' | '{' | '-' | '?')) => {
                        quote = Some(ch)
                    }
                    '#' if last.is_none_or(|c| c == ' ' || c == '\t') => break,
                    '[' | '{' => {
                        flow += 1;
                        if indents.len() + compact + flow > max {
                            return Some((li + 1, ci + 1));
                        }
                    }
                    ']' | '}' => flow = flow.saturating_sub(1),
                    _ => {}
                },
            }
            if ch != ' ' && ch != '\t' {
                prev = Some(ch);
            }
            last = Some(ch);
        }
    }
    None
}
