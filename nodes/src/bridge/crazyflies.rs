//! Crazyswarm2's own `crazyflies.yaml`: which Crazyflies fly and where they start.
//!
//! Robot ids: the `enabled: true` entries of `robots`, in the file's order, are robots 1, 2, …
//! (the first enabled entry is robot 1, whatever its name). Each one's `initial_position` is its
//! base station; the config's bases for the chosen start must be the same points (within
//! [`BASE_TOLERANCE_M`]) — a disagreement is an error naming both, never a silent choice.

use coverage_core::geom::{v2, Vec2};
use serde_norway::Value;
use std::path::Path;

/// How far a `initial_position` may be from the config's base of the same robot.
pub const BASE_TOLERANCE_M: f64 = 0.05;
/// More robots than this in one file is refused (a hostile or broken file).
pub const MAX_ROBOTS: usize = 256;
const MAX_FILE_BYTES: u64 = 4 << 20;

/// One enabled Crazyflie.
#[derive(Clone, Debug, PartialEq)]
pub struct Crazyflie {
    /// Its name in Crazyswarm2 (`cf231`): the namespace of its topics and services.
    pub name: String,
    /// `initial_position`, m (world frame).
    pub initial_position: [f64; 3],
    /// `robot_types.<type>.battery.voltage_critical`, V ([`DEFAULT_VOLTAGE_CRITICAL_V`] if absent).
    pub voltage_critical_v: f64,
}

/// Crazyswarm2's default `voltage_critical` of a Crazyflie 2.1 (one LiPo cell).
pub const DEFAULT_VOLTAGE_CRITICAL_V: f64 = 3.7;

/// Why `crazyflies.yaml` cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CrazyfliesError {
    #[error("{path}: {why}")]
    Read { path: String, why: String },
    #[error("{path}: {field}: {why}")]
    Field { path: String, field: String, why: String },
    #[error(
        "{path}: robots.{name}.initial_position ({x}, {y}) is {d:.3} m from robot {id}'s base ({bx}, {by}) in the \
         config (start {start}); they must agree within {BASE_TOLERANCE_M} m: edit one of them"
    )]
    BaseMismatch { path: String, name: String, id: usize, x: f64, y: f64, bx: f64, by: f64, d: f64, start: usize },
    #[error("{path}: {got} enabled robots, but the plan has {want} (robot N is the N-th enabled entry)")]
    Count { path: String, got: usize, want: usize },
}

/// The enabled robots of `crazyflies.yaml`, in file order.
pub fn load(path: &Path) -> Result<Vec<Crazyflie>, CrazyfliesError> {
    let p = path.display().to_string();
    let read = |why: String| CrazyfliesError::Read { path: p.clone(), why };
    let meta = std::fs::metadata(path).map_err(|e| read(e.to_string()))?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(read(format!("{} bytes; at most {MAX_FILE_BYTES} are read", meta.len())));
    }
    let text = std::fs::read_to_string(path).map_err(|e| read(e.to_string()))?;
    parse(&text, &p)
}

/// [`load`] of a file's text (`path` names it in errors).
pub fn parse(text: &str, path: &str) -> Result<Vec<Crazyflie>, CrazyfliesError> {
    let field = |field: &str, why: String| CrazyfliesError::Field { path: path.into(), field: field.into(), why };
    let doc: Value = serde_norway::from_str(text)
        .map_err(|e| CrazyfliesError::Read { path: path.into(), why: format!("not YAML: {e}") })?;
    let robots = doc.get("robots").ok_or_else(|| field("robots", "missing".into()))?;
    let map = robots.as_mapping().ok_or_else(|| field("robots", "must be a mapping of robot names".into()))?;
    if map.len() > MAX_ROBOTS {
        return Err(field("robots", format!("{} entries; at most {MAX_ROBOTS}", map.len())));
    }
    let mut out = Vec::new();
    for (k, v) in map {
        let name = k.as_str().ok_or_else(|| field("robots", format!("a robot name must be a string, got {k:?}")))?;
        let f = |n: &str| format!("robots.{name}.{n}");
        if !valid_name(name) {
            return Err(field(
                &format!("robots.{name}"),
                "a robot name must be a ROS name token: a letter, then letters, digits or '_' (at most 64)".into(),
            ));
        }
        let enabled = match v.get("enabled") {
            None => return Err(field(&f("enabled"), "missing".into())),
            Some(Value::Bool(b)) => *b,
            Some(other) => return Err(field(&f("enabled"), format!("must be true or false, got {other:?}"))),
        };
        if !enabled {
            continue;
        }
        let pos = v.get("initial_position").ok_or_else(|| field(&f("initial_position"), "missing".into()))?;
        let seq = pos
            .as_sequence()
            .filter(|s| s.len() == 3)
            .ok_or_else(|| field(&f("initial_position"), format!("must be [x, y, z] in metres, got {pos:?}")))?;
        let mut xyz = [0.0; 3];
        for (a, c) in seq.iter().enumerate() {
            xyz[a] = c.as_f64().filter(|x| x.is_finite() && x.abs() <= 1e6).ok_or_else(|| {
                field(&format!("{}[{a}]", f("initial_position")), format!("not a finite number: {c:?}"))
            })?;
        }
        let voltage_critical_v = match v.get("type").and_then(Value::as_str) {
            Some(t) => match doc.get("robot_types").and_then(|r| r.get(t)) {
                None => return Err(field(&f("type"), format!("'{t}' is not in robot_types"))),
                Some(rt) => match rt.get("battery").and_then(|b| b.get("voltage_critical")) {
                    None => DEFAULT_VOLTAGE_CRITICAL_V,
                    Some(c) => c.as_f64().filter(|x| x.is_finite() && (2.5..=5.0).contains(x)).ok_or_else(|| {
                        field(
                            &format!("robot_types.{t}.battery.voltage_critical"),
                            format!("must be a voltage in [2.5, 5.0], got {c:?}"),
                        )
                    })?,
                },
            },
            None => DEFAULT_VOLTAGE_CRITICAL_V,
        };
        out.push(Crazyflie { name: name.to_owned(), initial_position: xyz, voltage_critical_v });
    }
    if out.is_empty() {
        return Err(field("robots", "no robot has enabled: true".into()));
    }
    Ok(out)
}

fn valid_name(s: &str) -> bool {
    let mut c = s.chars();
    s.len() <= 64
        && c.next().is_some_and(|a| a.is_ascii_alphabetic())
        && c.all(|a| a.is_ascii_alphanumeric() || a == '_')
}

/// The robots against the plan's team and bases: one robot per plan robot, each at its base.
pub fn check_against(cfs: &[Crazyflie], bases: &[Vec2], start: usize, path: &str) -> Result<(), CrazyfliesError> {
    if cfs.len() != bases.len() {
        return Err(CrazyfliesError::Count { path: path.into(), got: cfs.len(), want: bases.len() });
    }
    for (i, (cf, b)) in cfs.iter().zip(bases).enumerate() {
        let p = v2(cf.initial_position[0], cf.initial_position[1]);
        let d = (p - *b).norm();
        if d.is_nan() || d > BASE_TOLERANCE_M {
            return Err(CrazyfliesError::BaseMismatch {
                path: path.into(),
                name: cf.name.clone(),
                id: i + 1,
                x: p.x,
                y: p.y,
                bx: b.x,
                by: b.y,
                d,
                start,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = "fileversion: 3\nrobots:\n  cf7:\n    enabled: true\n    initial_position: [1.0, 0.5, 0.0]\n    type: cf21\n  cf2:\n    enabled: false\n    initial_position: [9.0, 9.0, 0.0]\n  cf3:\n    enabled: true\n    initial_position: [0.0, 2.0, 0.0]\nrobot_types:\n  cf21:\n    battery: {voltage_warning: 3.8, voltage_critical: 3.65}\n";

    #[test]
    fn enabled_robots_in_file_order_are_robots_1_to_n() {
        let cfs = parse(FILE, "c.yaml").unwrap();
        let names: Vec<&str> = cfs.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["cf7", "cf3"]);
        assert_eq!(cfs[1].initial_position, [0.0, 2.0, 0.0]);
        assert_eq!(cfs[0].voltage_critical_v, 3.65, "from robot_types.cf21");
        assert_eq!(cfs[1].voltage_critical_v, DEFAULT_VOLTAGE_CRITICAL_V, "no type");
        check_against(&cfs, &[v2(1.0, 0.5), v2(0.0, 2.01)], 0, "c.yaml").unwrap();
    }

    #[test]
    fn a_base_that_disagrees_is_an_error_naming_both() {
        let cfs = parse(FILE, "c.yaml").unwrap();
        let e = check_against(&cfs, &[v2(1.0, 0.5), v2(0.5, 2.0)], 2, "c.yaml").unwrap_err().to_string();
        assert!(e.contains("robots.cf3.initial_position (0, 2)") && e.contains("robot 2's base (0.5, 2)"), "{e}");
        let e = check_against(&cfs, &[v2(1.0, 0.5)], 0, "c.yaml").unwrap_err().to_string();
        assert!(e.contains("2 enabled robots, but the plan has 1"), "{e}");
    }

    #[test]
    fn bad_files_name_the_field() {
        for (text, want) in [
            ("robots: 3", "robots: must be a mapping"),
            ("x: 1", "robots: missing"),
            ("robots:\n  cf1: {enabled: yes_please, initial_position: [0, 0, 0]}", "robots.cf1.enabled"),
            ("robots:\n  cf1: {enabled: true, initial_position: [0, 0]}", "robots.cf1.initial_position"),
            ("robots:\n  cf1: {enabled: true, initial_position: [0, .nan, 0]}", "robots.cf1.initial_position[1]"),
            ("robots:\n  'a/b': {enabled: true, initial_position: [0, 0, 0]}", "robots.a/b"),
            ("robots:\n  cf1: {enabled: false, initial_position: [0, 0, 0]}", "no robot has enabled"),
            ("robots: [", "not YAML"),
            ("robots:\n  cf1: {enabled: true, initial_position: [0, 0, 0], type: big}", "robots.cf1.type: 'big'"),
            (
                "robots:\n  cf1: {enabled: true, initial_position: [0, 0, 0], type: t}\nrobot_types: {t: {battery: {voltage_critical: 9}}}",
                "robot_types.t.battery.voltage_critical",
            ),
        ] {
            let e = parse(text, "c.yaml").unwrap_err().to_string();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }
}
