//! ROS 2 parameters of the nodes, served by ros2-client's parameter services (`ros2 param
//! list/get/set/describe`, rclpy's `AsyncParameterClient`).
//!
//! Each node declares a [`ParamTable`]: every tunable with its start value (from the config, the
//! node's flags, then `--ros-args -p name:=value`), whether it is applied live, and its rule.
//! A set through the services is validated here first (a rejected value comes back with the
//! reason); read-only parameters accept only their start value. Accepted live values reach the
//! node's loop as [`ParamUpdate`]s on a channel, so the loop applies them between steps (never in
//! the middle of one).

use crate::error::NodeError;
use ros2_client::parameters::{NumericRange, ParameterDescriptor};
use ros2_client::{NodeOptions, ParameterValue};
use std::collections::BTreeMap;
use std::sync::Mutex;
use tokio::sync::mpsc::{unbounded_channel, UnboundedReceiver, UnboundedSender};

/// What values a parameter accepts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// A finite double with `min < v ≤ max` (`min_inclusive`: `min ≤ v ≤ max`).
    Double { min: f64, max: f64, min_inclusive: bool },
    /// 0 (off) or a finite double with `min ≤ v ≤ max`: a rate whose 0 disables its output.
    ZeroOr { min: f64, max: f64 },
    /// An integer with `min ≤ v ≤ max`.
    Integer { min: i64, max: i64 },
    /// Any value of the declared type.
    Any,
}

impl Rule {
    /// `min < v ≤ max`.
    pub const fn positive_up_to(max: f64) -> Rule {
        Rule::Double { min: 0.0, max, min_inclusive: false }
    }
    /// `0 ≤ v ≤ max`.
    pub const fn non_negative_up_to(max: f64) -> Rule {
        Rule::Double { min: 0.0, max, min_inclusive: true }
    }
    /// A rate that becomes a timer period: `MIN_RATE_HZ ≤ v ≤ max` (period at most
    /// 1 / [`MIN_RATE_HZ`], so it can never overflow a `Duration` or an `Instant`).
    pub const fn rate_hz(max: f64) -> Rule {
        Rule::Double { min: MIN_RATE_HZ, max, min_inclusive: true }
    }
    /// A rate as [`Rule::rate_hz`] where 0 means off.
    pub const fn rate_hz_or_off(max: f64) -> Rule {
        Rule::ZeroOr { min: MIN_RATE_HZ, max }
    }
}

/// The lowest rate a rate parameter or flag accepts: one tick every 100 s.
pub const MIN_RATE_HZ: f64 = 0.01;

/// The longest time a `_ms` parameter or flag accepts (10 min).
pub const MAX_MS: i64 = 600_000;

/// One declared parameter.
#[derive(Clone, Debug)]
pub struct ParamSpec {
    pub name: &'static str,
    pub value: ParameterValue,
    /// Applied while the node runs; otherwise read-only after start.
    pub live: bool,
    pub rule: Rule,
    /// One line for the README / logs: what it is, in which unit.
    pub doc: &'static str,
}

impl ParamSpec {
    pub fn live(name: &'static str, value: ParameterValue, rule: Rule, doc: &'static str) -> ParamSpec {
        ParamSpec { name, value, live: true, rule, doc }
    }
    pub fn fixed(name: &'static str, value: ParameterValue, doc: &'static str) -> ParamSpec {
        ParamSpec { name, value, live: false, rule: Rule::Any, doc }
    }
    /// A read-only parameter whose start value (flag or `-p`) must satisfy `rule`.
    pub fn fixed_in(name: &'static str, value: ParameterValue, rule: Rule, doc: &'static str) -> ParamSpec {
        ParamSpec { name, value, live: false, rule, doc }
    }

    /// What `describe_parameters` (`ros2 param describe`) reports: the doc line, read-only
    /// unless live, and the rule as a numeric range (what a range cannot say, an exclusive
    /// lower bound or "0 = off", in the additional constraints).
    pub fn descriptor(&self) -> ParameterDescriptor {
        let (range, additional_constraints) = match self.rule {
            Rule::Double { min, max, min_inclusive } => (
                NumericRange::FloatingPointRange { from_value: min, to_value: max, step: 0.0 },
                if min_inclusive { String::new() } else { format!("greater than {min}") },
            ),
            Rule::ZeroOr { min, max } => (
                NumericRange::FloatingPointRange { from_value: 0.0, to_value: max, step: 0.0 },
                format!("0 (off) or at least {min}"),
            ),
            Rule::Integer { min, max } => {
                (NumericRange::IntegerRange { from_value: min, to_value: max, step: 1 }, String::new())
            }
            Rule::Any => (NumericRange::NotSpecified, String::new()),
        };
        let additional_constraints = match (self.live, additional_constraints.is_empty()) {
            (true, _) => additional_constraints,
            (false, true) => "read-only after start".to_owned(),
            (false, false) => format!("{additional_constraints}; read-only after start"),
        };
        ParameterDescriptor {
            name: self.name.to_owned(),
            param_type: self.value.to_parameter_type(),
            description: self.doc.to_owned(),
            additional_constraints,
            read_only: !self.live,
            dynamic_typing: false,
            range,
        }
    }
}

/// A live parameter's new value, for the node's loop.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamUpdate {
    pub name: String,
    pub value: ParameterValue,
}

/// The receiving end the node's loop polls.
pub type ParamUpdates = UnboundedReceiver<ParamUpdate>;

/// A node's declared parameters.
#[derive(Clone, Debug, Default)]
pub struct ParamTable {
    specs: Vec<ParamSpec>,
    /// Read-only values the node learned after start (from its assignment), shared by every
    /// clone (the services' validator holds one): they replace the declared placeholder.
    learned: std::sync::Arc<Mutex<BTreeMap<String, ParameterValue>>>,
    /// Names given a value at start (`--ros-args -p`).
    overridden: std::collections::BTreeSet<String>,
}

impl ParamTable {
    /// The table with `use_sim_time` (read-only: our sim time is wired at start) appended.
    pub fn new(mut specs: Vec<ParamSpec>, use_sim_time: bool) -> ParamTable {
        specs.push(ParamSpec::fixed(
            "use_sim_time",
            ParameterValue::Boolean(use_sim_time),
            "stamps from /clock (set at start with --ros-args -p use_sim_time:=true)",
        ));
        ParamTable { specs, learned: Default::default(), overridden: Default::default() }
    }

    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }

    fn spec(&self, name: &str) -> Option<&ParamSpec> {
        self.specs.iter().find(|s| s.name == name)
    }

    /// The current (start) value of `name`.
    pub fn value(&self, name: &str) -> Option<&ParameterValue> {
        self.spec(name).map(|s| &s.value)
    }

    /// Applies `--ros-args -p name:=value` overrides (values parsed by the declared type, then
    /// checked by the parameter's rule), then checks every start value (those that came from
    /// flags or the config too) against its rule. `use_sim_time` is handled by the ROS-argument
    /// parser.
    pub fn apply_overrides(&mut self, overrides: &[(String, String)]) -> Result<(), NodeError> {
        self.override_values(overrides)?;
        self.check_start_values()
    }

    /// Every parameter's current value against its rule; the error names the parameter, its
    /// flag spelling and the value.
    pub fn check_start_values(&self) -> Result<(), NodeError> {
        for s in &self.specs {
            check_rule(s.name, s.rule, &s.value).map_err(|e| {
                NodeError::Usage(format!("{e} (flag --{}, parameter {})", s.name.replace('_', "-"), s.name))
            })?;
        }
        Ok(())
    }

    fn override_values(&mut self, overrides: &[(String, String)]) -> Result<(), NodeError> {
        for (name, text) in overrides {
            if name == "use_sim_time" {
                continue;
            }
            let names = self.specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", ");
            let Some(spec) = self.specs.iter_mut().find(|s| s.name == name) else {
                return Err(NodeError::Usage(format!(
                    "--ros-args -p {name}:={text}: unknown parameter '{name}' (this node has: {names})"
                )));
            };
            let usage = |e: &dyn std::fmt::Display| NodeError::Usage(format!("--ros-args -p {name}:={text}: {e}"));
            let value = parse_as(&spec.value, text).map_err(|e| usage(&e))?;
            check_rule(spec.name, spec.rule, &value).map_err(|e| usage(&e))?;
            spec.value = value;
            self.overridden.insert(name.clone());
        }
        Ok(())
    }

    /// Whether `name` was given a value at start (`--ros-args -p`).
    pub fn was_overridden(&self, name: &str) -> bool {
        self.overridden.contains(name)
    }

    /// Whether a set of `name` to `value` is accepted while running; the error is the reason
    /// `ros2 param set` shows.
    pub fn check_set(&self, name: &str, value: &ParameterValue) -> Result<(), ParamError> {
        let Some(spec) = self.spec(name) else {
            return Err(ParamError::Unknown { name: name.into() });
        };
        if std::mem::discriminant(value) != std::mem::discriminant(&spec.value) {
            return Err(ParamError::WrongType {
                name: name.into(),
                expected: type_name(&spec.value),
                got: value.clone(),
            });
        }
        if !spec.live {
            let learned = self.learned.lock().unwrap_or_else(|p| p.into_inner()).get(name).cloned();
            let current = learned.as_ref().unwrap_or(&spec.value);
            return if same_value(value, current) {
                Ok(())
            } else {
                Err(ParamError::ReadOnly { name: name.into(), current: current.clone() })
            };
        }
        check_rule(name, spec.rule, value)
    }

    /// Sets read-only parameter `name` to a value the node learned after start (a fact its
    /// assignment carries), so `ros2 param get` shows it; sets of any other value stay refused.
    pub fn learn(&self, node: &ros2_client::Node, name: &str, value: ParameterValue) {
        self.learned.lock().unwrap_or_else(|p| p.into_inner()).insert(name.to_owned(), value.clone());
        if let Err(e) = node.set_parameter(name, value) {
            log::warn!("parameter {name}: could not publish the learned value: {e}");
        }
    }

    /// `base` with every parameter declared, the validator ([`ParamTable::check_set`]) and a set
    /// action that forwards changed live values to the returned channel.
    pub fn node_options(&self, base: NodeOptions) -> (NodeOptions, ParamUpdates) {
        let (tx, rx) = unbounded_channel();
        let mut opts = base.start_parameter_services(true);
        for s in &self.specs {
            opts = opts.declare_parameter(s.name, s.value.clone()).describe_parameter(s.descriptor());
        }
        let table = self.clone();
        let current: BTreeMap<String, ParameterValue> =
            self.specs.iter().map(|s| (s.name.to_owned(), s.value.clone())).collect();
        let forward = Forward { current: Mutex::new(current), tx };
        let opts = opts
            .parameter_validator(Box::new(move |name, value| table.check_set(name, value).map_err(|e| e.to_string())))
            .parameter_set_action(Box::new(move |name, value| {
                forward.send(name, value);
                Ok(())
            }));
        (opts, rx)
    }
}

/// The set action's state: the values the loop knows, so only changes are sent.
struct Forward {
    current: Mutex<BTreeMap<String, ParameterValue>>,
    tx: UnboundedSender<ParamUpdate>,
}

impl Forward {
    fn send(&self, name: &str, value: &ParameterValue) {
        let mut cur = self.current.lock().unwrap_or_else(|p| p.into_inner());
        if cur.get(name).is_some_and(|c| same_value(c, value)) {
            return;
        }
        cur.insert(name.to_owned(), value.clone());
        log::info!("parameter {name} set to {}", describe(value));
        // A closed channel means the node's loop has ended: nothing left to apply.
        let _ = self.tx.send(ParamUpdate { name: name.to_owned(), value: value.clone() });
    }
}

/// Equal values, doubles by their bits (a NaN placeholder equals itself).
fn same_value(a: &ParameterValue, b: &ParameterValue) -> bool {
    match (a, b) {
        (ParameterValue::Double(x), ParameterValue::Double(y)) => x.to_bits() == y.to_bits() || x == y,
        _ => a == b,
    }
}

/// Why a value of a parameter is refused: it breaks the parameter's rule, or (a set while
/// running) it is of another type, of no parameter, or for a read-only one.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("'{name}' is not a parameter of this node")]
    Unknown { name: String },
    /// `expected` is the declared type ("a double").
    #[error("{name}: expected {expected}, got {}", describe(got))]
    WrongType { name: String, expected: &'static str, got: ParameterValue },
    #[error(
        "{name} is read-only after start (it is {}); set it in the config or with --ros-args -p {name}:=... \
         and restart the node",
        describe(current)
    )]
    ReadOnly { name: String, current: ParameterValue },
    #[error("{name} = {value:?}: must be a finite number in {}{min}, {max}]", if *min_inclusive { "[" } else { "(" })]
    DoubleOutOfRange { name: String, value: f64, min: f64, max: f64, min_inclusive: bool },
    #[error("{name} = {value:?}: must be 0 (off) or a finite number in [{min}, {max}]")]
    NotZeroOrInRange { name: String, value: f64, min: f64, max: f64 },
    #[error("{name} = {value}: must be an integer from {min} to {max}")]
    IntegerOutOfRange { name: String, value: i64, min: i64, max: i64 },
    /// A value of a type the rule does not take.
    #[error("{name}: unexpected value {}", describe(value))]
    Unexpected { name: String, value: ParameterValue },
}

fn check_rule(name: &str, rule: Rule, value: &ParameterValue) -> Result<(), ParamError> {
    let name = || name.to_owned();
    match (rule, value) {
        (Rule::Any, _) => Ok(()),
        (Rule::Double { min, max, min_inclusive }, ParameterValue::Double(v)) => {
            let lower_ok = if min_inclusive { *v >= min } else { *v > min };
            if v.is_finite() && lower_ok && *v <= max {
                Ok(())
            } else {
                Err(ParamError::DoubleOutOfRange { name: name(), value: *v, min, max, min_inclusive })
            }
        }
        (Rule::ZeroOr { min, max }, ParameterValue::Double(v)) => {
            if *v == 0.0 || (v.is_finite() && *v >= min && *v <= max) {
                Ok(())
            } else {
                Err(ParamError::NotZeroOrInRange { name: name(), value: *v, min, max })
            }
        }
        (Rule::Integer { min, max }, ParameterValue::Integer(v)) => {
            if (min..=max).contains(v) {
                Ok(())
            } else {
                Err(ParamError::IntegerOutOfRange { name: name(), value: *v, min, max })
            }
        }
        (_, v) => Err(ParamError::Unexpected { name: name(), value: v.clone() }),
    }
}

/// Why command-line text is not a value of a parameter's type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ParseValueError {
    #[error("expected true or false")]
    NotBoolean,
    #[error("expected an integer")]
    NotInteger,
    #[error("expected a number")]
    NotNumber,
    /// `type_name` is the declared type ("a byte array").
    #[error("{type_name} parameters cannot be set on the command line")]
    NotSettable { type_name: &'static str },
}

/// Parses command-line text as the type of `like` (an integer is accepted for a double).
fn parse_as(like: &ParameterValue, text: &str) -> Result<ParameterValue, ParseValueError> {
    let t = text.trim();
    match like {
        ParameterValue::Boolean(_) => match t {
            "true" | "True" | "TRUE" => Ok(ParameterValue::Boolean(true)),
            "false" | "False" | "FALSE" => Ok(ParameterValue::Boolean(false)),
            _ => Err(ParseValueError::NotBoolean),
        },
        ParameterValue::Integer(_) => t.parse().map(ParameterValue::Integer).map_err(|_| ParseValueError::NotInteger),
        ParameterValue::Double(_) => t.parse().map(ParameterValue::Double).map_err(|_| ParseValueError::NotNumber),
        ParameterValue::String(_) => Ok(ParameterValue::String(t.trim_matches(|c| c == '"' || c == '\'').to_owned())),
        other => Err(ParseValueError::NotSettable { type_name: type_name(other) }),
    }
}

fn type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "a boolean",
        ParameterValue::Integer(_) => "an integer",
        ParameterValue::Double(_) => "a double",
        ParameterValue::String(_) => "a string",
        ParameterValue::ByteArray(_) => "a byte array",
        ParameterValue::BooleanArray(_) => "a boolean array",
        ParameterValue::IntegerArray(_) => "an integer array",
        ParameterValue::DoubleArray(_) => "a double array",
        ParameterValue::StringArray(_) => "a string array",
    }
}

/// "a double 2.5", "a string 'x'": for messages.
pub fn describe(v: &ParameterValue) -> String {
    match v {
        ParameterValue::Boolean(b) => format!("a boolean {b}"),
        ParameterValue::Integer(i) => format!("an integer {i}"),
        ParameterValue::Double(d) => format!("a double {d}"),
        ParameterValue::String(s) => format!("a string '{s}'"),
        other => type_name(other).to_owned(),
    }
}

/// The f64 of a Double (ints widened), for applying updates.
pub fn as_f64(v: &ParameterValue) -> Option<f64> {
    match v {
        ParameterValue::Double(d) => Some(*d),
        ParameterValue::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The i64 of an Integer.
pub fn as_i64(v: &ParameterValue) -> Option<i64> {
    match v {
        ParameterValue::Integer(i) => Some(*i),
        _ => None,
    }
}

/// The bool of a Boolean.
pub fn as_bool(v: &ParameterValue) -> Option<bool> {
    match v {
        ParameterValue::Boolean(b) => Some(*b),
        _ => None,
    }
}

/// The plan's selection as read-only parameters of a node that learns it from its assignment:
/// placeholders until then (empty scenario, ℓ and start −1, dt NaN).
pub fn plan_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::fixed("scenario", ParameterValue::String(String::new()), "scenario name (from the assignment)"),
        ParamSpec::fixed("regions", ParameterValue::Integer(-1), "ℓ, the number of regions (from the assignment)"),
        ParamSpec::fixed("start", ParameterValue::Integer(-1), "base-station set, 0-based (from the assignment)"),
        ParamSpec::fixed("dt_s", ParameterValue::Double(f64::NAN), "simulation step, s (from the assignment)"),
    ]
}

/// The plan fields of `a` as the learned values of [`plan_specs`].
pub fn plan_values(a: &coverage_msgs::coverage_swarm_msgs::RegionAssignment) -> [(&'static str, ParameterValue); 4] {
    [
        ("scenario", ParameterValue::String(a.scenario.clone())),
        ("regions", ParameterValue::Integer(i64::from(a.region_count))),
        ("start", ParameterValue::Integer(i64::from(a.start))),
        ("dt_s", ParameterValue::Double(a.dt_s)),
    ]
}

/// The scenario selection as read-only parameters (every node has them).
pub fn selection_specs(sel: &crate::plan::Selection) -> Vec<ParamSpec> {
    vec![
        ParamSpec::fixed("scenario", ParameterValue::String(sel.scenario.clone()), "scenario name"),
        ParamSpec::fixed("regions", ParameterValue::Integer(sel.regions as i64), "ℓ, the number of regions"),
        ParamSpec::fixed("start", ParameterValue::Integer(sel.start as i64), "base-station set, 0-based"),
        ParamSpec::fixed("dt_s", ParameterValue::Double(sel.dt_s()), "simulation step, s"),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use ParameterValue as V;

    fn table() -> ParamTable {
        ParamTable::new(
            vec![
                ParamSpec::live("gain", V::Double(1.0), Rule::positive_up_to(10.0), "a gain"),
                ParamSpec::live("rate_hz", V::Double(5.0), Rule::non_negative_up_to(50.0), "a rate"),
                ParamSpec::live("timeout_ms", V::Integer(500), Rule::Integer { min: 1, max: 1000 }, "a deadline"),
                ParamSpec::fixed("robot", V::Integer(3), "robot id"),
                ParamSpec::fixed("mode", V::String("lockstep".into()), "mode"),
            ],
            false,
        )
    }

    #[test]
    fn descriptors_carry_the_doc_the_range_and_read_only() {
        let d: BTreeMap<_, _> = table().specs().iter().map(|s| (s.name, s.descriptor())).collect();
        let gain = &d["gain"];
        assert_eq!((gain.description.as_str(), gain.read_only), ("a gain", false));
        assert_eq!(gain.range, NumericRange::FloatingPointRange { from_value: 0.0, to_value: 10.0, step: 0.0 });
        assert_eq!(gain.additional_constraints, "greater than 0");
        assert_eq!(d["rate_hz"].additional_constraints, "", "an inclusive minimum is all in the range");
        assert_eq!(d["timeout_ms"].range, NumericRange::IntegerRange { from_value: 1, to_value: 1000, step: 1 });
        let robot = &d["robot"];
        assert!(robot.read_only && robot.range == NumericRange::NotSpecified, "{robot:?}");
        assert_eq!(robot.additional_constraints, "read-only after start");
        assert!(d["use_sim_time"].read_only);
        let off = ParamSpec::live("grid_rate_hz", V::Double(2.0), Rule::rate_hz_or_off(50.0), "grid").descriptor();
        assert_eq!(off.range, NumericRange::FloatingPointRange { from_value: 0.0, to_value: 50.0, step: 0.0 });
        assert_eq!(off.additional_constraints, format!("0 (off) or at least {MIN_RATE_HZ}"));
    }

    #[test]
    fn live_values_are_checked_against_their_rule() {
        let t = table();
        assert!(t.check_set("gain", &V::Double(2.5)).is_ok());
        assert!(t.check_set("gain", &V::Double(10.0)).is_ok());
        let e = t.check_set("gain", &V::Double(0.0)).unwrap_err().to_string();
        assert!(e.contains("gain = 0") && e.contains("(0, 10]"), "{e}");
        assert!(t.check_set("gain", &V::Double(f64::NAN)).is_err());
        assert!(t.check_set("rate_hz", &V::Double(0.0)).is_ok(), "inclusive minimum");
        let e = t.check_set("timeout_ms", &V::Integer(0)).unwrap_err().to_string();
        assert!(e.contains("from 1 to 1000"), "{e}");
        let e = t.check_set("gain", &V::Integer(2)).unwrap_err().to_string();
        assert!(e.contains("expected a double, got an integer 2"), "{e}");
    }

    #[test]
    fn read_only_values_accept_only_their_start_value() {
        let t = table();
        assert!(t.check_set("robot", &V::Integer(3)).is_ok());
        let e = t.check_set("robot", &V::Integer(4)).unwrap_err().to_string();
        assert!(e.contains("robot is read-only after start") && e.contains("an integer 3"), "{e}");
        assert!(t.check_set("use_sim_time", &V::Boolean(false)).is_ok());
        assert!(t.check_set("use_sim_time", &V::Boolean(true)).unwrap_err().to_string().contains("read-only"));
        assert!(t.check_set("nope", &V::Integer(1)).unwrap_err().to_string().contains("not a parameter"));
    }

    #[test]
    fn overrides_parse_by_declared_type_and_name_what_is_wrong() {
        let mut t = table();
        let o = |n: &str, v: &str| vec![(n.to_owned(), v.to_owned())];
        t.apply_overrides(&o("gain", "3")).unwrap();
        assert_eq!(t.value("gain"), Some(&V::Double(3.0)));
        t.apply_overrides(&o("mode", "'realtime'")).unwrap();
        assert_eq!(t.value("mode"), Some(&V::String("realtime".into())));
        // The start value of a read-only parameter may be set on the command line.
        t.apply_overrides(&o("robot", "5")).unwrap();
        assert!(t.check_set("robot", &V::Integer(5)).is_ok());
        let e = t.apply_overrides(&o("gain", "11")).unwrap_err().to_string();
        assert!(e.contains("-p gain:=11") && e.contains("(0, 10]"), "{e}");
        let e = t.apply_overrides(&o("timeout_ms", "1.5")).unwrap_err().to_string();
        assert!(e.contains("expected an integer"), "{e}");
        let e = t.apply_overrides(&o("gian", "1")).unwrap_err().to_string();
        assert!(e.contains("unknown parameter 'gian'") && e.contains("gain, rate_hz"), "{e}");
    }

    #[test]
    fn rates_have_a_floor_so_their_period_cannot_overflow() {
        let t = ParamTable::new(
            vec![
                ParamSpec::live("rate_hz", V::Double(50.0), Rule::rate_hz(1000.0), "a rate"),
                ParamSpec::live("diag_hz", V::Double(2.0), Rule::rate_hz_or_off(100.0), "a rate, 0 = off"),
            ],
            false,
        );
        // The values that panicked `Duration::from_secs_f64(1 / hz)` are refused by the rule.
        for bad in [1e-300, 5e-324, 0.009, -1.0, f64::NAN, f64::INFINITY, 1000.5] {
            let e = t.check_set("rate_hz", &V::Double(bad)).unwrap_err().to_string();
            assert!(e.contains("[0.01, 1000]"), "{bad}: {e}");
        }
        for bad in [1e-300, 5e-324, -0.0001, f64::NAN, 100.5] {
            let e = t.check_set("diag_hz", &V::Double(bad)).unwrap_err().to_string();
            assert!(e.contains("0 (off) or a finite number in [0.01, 100]"), "{bad}: {e}");
        }
        assert!(t.check_set("rate_hz", &V::Double(MIN_RATE_HZ)).is_ok());
        assert!(t.check_set("rate_hz", &V::Double(1000.0)).is_ok());
        assert!(t.check_set("diag_hz", &V::Double(0.0)).is_ok());
        assert!(t.check_set("diag_hz", &V::Double(0.01)).is_ok());
        // Every accepted rate gives a period of at most 100 s.
        assert!(crate::conv::period_from_hz(MIN_RATE_HZ) <= std::time::Duration::from_secs(100));
    }

    #[test]
    fn start_values_from_flags_and_overrides_are_checked_by_their_rules() {
        let mut t = ParamTable::new(
            vec![
                ParamSpec::live("diagnostics_rate_hz", V::Double(1e-300), Rule::rate_hz_or_off(100.0), "a rate"),
                ParamSpec::fixed_in("trail_s", V::Double(20.0), Rule::positive_up_to(3600.0), "a length"),
            ],
            false,
        );
        // A bad start value (from a flag) is named with its flag and parameter spelling.
        let e = t.apply_overrides(&[]).unwrap_err().to_string();
        assert!(e.contains("diagnostics_rate_hz = 1e-300: must be 0 (off)"), "{e}");
        assert!(e.contains("flag --diagnostics-rate-hz"), "{e}");
        let o = |n: &str, v: &str| vec![(n.to_owned(), v.to_owned())];
        t.apply_overrides(&o("diagnostics_rate_hz", "0")).unwrap();
        let e = t.apply_overrides(&o("diagnostics_rate_hz", "1e-300")).unwrap_err().to_string();
        assert!(e.contains("-p diagnostics_rate_hz:=1e-300"), "{e}");
        // A read-only parameter with a rule checks its start value too.
        let e = t.apply_overrides(&o("trail_s", "1e300")).unwrap_err().to_string();
        assert!(e.contains("-p trail_s:=1e300") && e.contains("(0, 3600]"), "{e}");
        t.apply_overrides(&o("trail_s", "60")).unwrap();
        assert!(t.check_set("trail_s", &V::Double(61.0)).unwrap_err().to_string().contains("read-only"));
    }

    #[test]
    fn no_value_of_any_type_is_accepted_where_it_does_not_belong() {
        let t = table();
        let values = [
            V::NotSet,
            V::Boolean(true),
            V::Integer(i64::MIN),
            V::Integer(i64::MAX),
            V::Double(f64::NAN),
            V::Double(-f64::MAX),
            V::String("1e300".into()),
            V::ByteArray(vec![0; 3]),
            V::BooleanArray(vec![true]),
            V::IntegerArray(vec![1]),
            V::DoubleArray(vec![f64::INFINITY]),
            V::StringArray(vec!["x".into()]),
        ];
        for spec in t.specs() {
            for v in &values {
                let same_type = std::mem::discriminant(v) == std::mem::discriminant(&spec.value);
                let r = t.check_set(spec.name, v);
                if !same_type {
                    assert!(r.is_err(), "{} accepted {v:?}", spec.name);
                }
                if let (Ok(()), Some(x)) = (&r, as_f64(v)) {
                    assert!(x.is_finite(), "{} accepted {v:?}", spec.name);
                }
            }
        }
    }

    #[test]
    fn set_action_forwards_only_changes() {
        let t = table();
        let (tx, mut rx) = unbounded_channel();
        let cur = t.specs().iter().map(|s| (s.name.to_owned(), s.value.clone())).collect();
        let f = Forward { current: Mutex::new(cur), tx };
        f.send("gain", &V::Double(1.0)); // the start value: nothing to do
        f.send("gain", &V::Double(2.0));
        f.send("gain", &V::Double(2.0));
        f.send("gain", &V::Double(1.0));
        let got: Vec<ParamUpdate> = std::iter::from_fn(|| rx.try_recv().ok()).collect();
        let vals: Vec<&V> = got.iter().map(|u| &u.value).collect();
        assert_eq!(vals, vec![&V::Double(2.0), &V::Double(1.0)]);
    }
}
