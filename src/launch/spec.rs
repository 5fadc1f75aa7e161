//! The spec walker: YAML → validated [`LaunchPlan`](super::LaunchPlan). Every entry is checked, every
//! substitution evaluated, before anything is started.

use super::subst::{subst_text, subst_words, ConfigLookupError, Lookup, SubstError, MAX_VALUE_BYTES};
use super::supervise::{OnExit, Policy};
use super::{LaunchPlan, NodeProc, MAX_CONFIG_BYTES, MAX_ENTRIES, MAX_EXPANDED_BYTES, MAX_FOR_EACH_VALUES, MAX_NODES};
use anyhow::{anyhow, bail, Result};
use coverage_core::config::Config;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_norway::{Mapping, Value};
use std::cell::{Cell, RefCell};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::rc::Rc;
use std::sync::Arc;
use std::time::Duration;

/// A scalar read as text (YAML `3`, `true` and `"x"` are all accepted where a string is expected).
#[derive(Debug, Clone)]
struct Text(String);

impl<'de> Deserialize<'de> for Text {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match Value::deserialize(d)? {
            Value::String(s) => Ok(Text(s)),
            Value::Bool(b) => Ok(Text(b.to_string())),
            Value::Number(n) => Ok(Text(n.to_string())),
            other => Err(serde::de::Error::custom(format!("expected a string, found {}", kind(&other)))),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArgEntry {
    name: Text,
    default: Option<Text>,
    #[allow(dead_code)]
    description: Option<Text>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NameValue {
    name: Text,
    value: Text,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NameOnly {
    name: Text,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PushNs {
    namespace: Text,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Param {
    name: Text,
    value: Value,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Remap {
    from: Text,
    to: Text,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeEntry {
    pkg: Option<Text>,
    exec: Text,
    name: Option<Text>,
    namespace: Option<Text>,
    output: Option<Text>,
    args: Option<Text>,
    ros_args: Option<Text>,
    #[serde(default)]
    param: Vec<Param>,
    #[serde(default)]
    remap: Vec<Remap>,
    #[serde(default)]
    env: Vec<NameValue>,
    exit_on_done: Option<Text>,
    respawn: Option<Text>,
    respawn_delay: Option<Text>,
    respawn_max_retries: Option<Text>,
    on_exit: Option<Text>,
    #[serde(rename = "if")]
    if_: Option<Text>,
    unless: Option<Text>,
}

/// The longest `respawn_delay`, seconds (a day).
pub(super) const MAX_RESPAWN_DELAY_S: f64 = 86_400.0;

/// A `group` without its `children` (read separately, so that they are not copied).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GroupHead {
    scoped: Option<Text>,
    #[serde(rename = "if")]
    if_: Option<Text>,
    unless: Option<Text>,
}

/// A `for_each` without its `children`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ForEachHead {
    var: Text,
    range: Option<Text>,
    values: Option<Text>,
    #[serde(rename = "if")]
    if_: Option<Text>,
    unless: Option<Text>,
}

const ENTRIES: &str = "arg, let, set_env, unset_env, push-ros-namespace, node, group, for_each";

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Sequence(_) => "a list",
        Value::Mapping(_) => "a map",
        Value::Tagged(_) => "a tagged value",
    }
}

/// The launch configurations and environment in force at one point of the walk.
#[derive(Clone, Default)]
struct Scope {
    /// Shared strings: a scoped group or a `for_each` iteration copies the map, not the values.
    vars: BTreeMap<Rc<str>, Rc<str>>,
    /// `set_env` (Some) / `unset_env` (None) in order of the keys' first appearance.
    env: Vec<(String, Option<String>)>,
    /// The pushed namespace, absolute ("" = none pushed).
    ns: String,
}

/// Config files read by `$(scenario_robots ...)` / `$(allocation_regions ...)`, by path as written.
type Configs = RefCell<BTreeMap<String, Result<Rc<Config>, ConfigLookupError>>>;

struct Ctx<'a> {
    scope: &'a Scope,
    env: &'a dyn Fn(&str) -> Option<String>,
    dir: &'a str,
    configs: &'a Configs,
}

impl Ctx<'_> {
    /// Loads (once) and validates a config file; a path that is not a regular file, or one above
    /// [`MAX_CONFIG_BYTES`], is refused before it is read.
    fn config(&self, path: &str) -> Result<Rc<Config>, ConfigLookupError> {
        if let Some(c) = self.configs.borrow().get(path) {
            return c.clone();
        }
        let config = || path.to_string();
        let r = match std::fs::metadata(path) {
            Err(e) => Err(ConfigLookupError::Unreadable { config: config(), error: Arc::new(e) }),
            Ok(m) if !m.is_file() => Err(ConfigLookupError::NotAFile { config: config() }),
            Ok(m) if m.len() > MAX_CONFIG_BYTES => Err(ConfigLookupError::TooBig { config: config(), bytes: m.len() }),
            Ok(_) => Config::load(Path::new(path)).map(Rc::new).map_err(|e| ConfigLookupError::Load(Arc::new(e))),
        };
        self.configs.borrow_mut().insert(path.to_string(), r.clone());
        r
    }
}

impl Lookup for Ctx<'_> {
    fn var(&self, name: &str) -> Option<&str> {
        self.scope.vars.get(name).map(|v| &**v)
    }
    fn var_names(&self) -> Vec<String> {
        self.scope.vars.keys().map(|k| k.to_string()).collect()
    }
    fn env(&self, name: &str) -> Option<String> {
        match self.scope.env.iter().find(|(k, _)| k == name) {
            Some((_, v)) => v.clone(),
            None => (self.env)(name),
        }
    }
    fn dirname(&self) -> String {
        self.dir.to_string()
    }
    fn scenario_robots(&self, config: &str, scenario: &str) -> Result<usize, ConfigLookupError> {
        let cfg = self.config(config)?;
        let sc = cfg.scenario(scenario).ok_or_else(|| ConfigLookupError::NoScenario {
            config: config.into(),
            scenario: scenario.into(),
            known: cfg.scenarios.iter().map(|s| s.name.clone()).collect(),
        })?;
        cfg.robot_sets
            .get(&sc.robots)
            .map(|r| r.radii_m.len())
            .ok_or_else(|| ConfigLookupError::NoRobotSet { config: config.into(), scenario: scenario.into() })
    }
    fn allocation_regions(&self, config: &str) -> Result<usize, ConfigLookupError> {
        let l = self.config(config)?.allocation.regions;
        if l == coverage_core::auto_l::AUTO {
            return Err(ConfigLookupError::AutoRegions { config: config.into() });
        }
        Ok(l)
    }
}

pub(super) struct Walker<'a> {
    file: &'a Path,
    dir: String,
    env: &'a dyn Fn(&str) -> Option<String>,
    nodes: Vec<NodeProc>,
    labels: BTreeSet<String>,
    /// Declared args with their resolved values, in declaration order (first declaration wins).
    args: Vec<(String, String)>,
    configs: Configs,
    /// Entries walked so far (a `for_each` counts its children once per value).
    entries: usize,
    /// Bytes of text substituted so far: every evaluated field's source and result.
    expanded: Cell<usize>,
}

/// A rough size of a YAML subtree: its scalars' bytes plus one per node (for `for_each` estimates).
fn yaml_size(v: &Value) -> usize {
    1 + match v {
        Value::String(s) => s.len(),
        Value::Number(_) | Value::Bool(_) | Value::Null => 4,
        Value::Sequence(s) => s.iter().map(yaml_size).sum(),
        Value::Mapping(m) => m.iter().map(|(k, v)| yaml_size(k) + yaml_size(v)).sum(),
        Value::Tagged(t) => yaml_size(&t.value),
    }
}

/// The number of entries walking `entries` visits: into `group` children once, into `for_each`
/// children once per value when its `range` is written without substitutions, else once.
fn entry_count(entries: &[Value]) -> usize {
    entries
        .iter()
        .map(|e| {
            1usize.saturating_add(match single_key(e) {
                Some(("group", Value::Sequence(c))) => entry_count(c),
                Some((key @ ("group" | "for_each"), Value::Mapping(m))) => match m.get("children") {
                    Some(Value::Sequence(c)) => {
                        let times = match (key, m.get("range")) {
                            ("for_each", Some(Value::String(r))) if !r.contains("$(") => {
                                parse_range(r).map_or(1, |v| v.len().max(1))
                            }
                            _ => 1,
                        };
                        entry_count(c).saturating_mul(times)
                    }
                    _ => 0,
                },
                _ => 0,
            })
        })
        .fold(0, usize::saturating_add)
}

/// A YAML document nested deeper than allowed: `path` is the first collection found deeper
/// (`launch[3].node.param[0]`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}: YAML nested more than {max} levels deep")]
pub struct TooDeep {
    pub path: String,
    pub max: usize,
}

/// Checks that `v` nests at most `max` maps / lists below the top-level map.
pub(super) fn check_depth(v: &Value, max: usize) -> Result<(), TooDeep> {
    fn go(v: &Value, depth: usize, max: usize, path: &mut String) -> Result<(), TooDeep> {
        let collection = matches!(v, Value::Sequence(_) | Value::Mapping(_) | Value::Tagged(_));
        if collection && depth > max {
            return Err(TooDeep { path: path.trim_start_matches('.').to_string(), max });
        }
        let len = path.len();
        match v {
            Value::Sequence(s) => {
                for (i, x) in s.iter().enumerate() {
                    path.push_str(&format!("[{i}]"));
                    go(x, depth + 1, max, path)?;
                    path.truncate(len);
                }
            }
            Value::Mapping(m) => {
                for (k, x) in m {
                    let key = k.as_str().map_or_else(|| "?".to_string(), |k| k.chars().take(40).collect());
                    path.push_str(&format!(".{key}"));
                    go(k, depth + 1, max, path)?;
                    go(x, depth + 1, max, path)?;
                    path.truncate(len);
                }
            }
            Value::Tagged(t) => go(&t.value, depth + 1, max, path)?,
            _ => {}
        }
        Ok(())
    }
    let mut path = String::new();
    go(v, 0, max, &mut path)
}

/// A `group` / `for_each` body split into its head (every key but `children`) and its children.
fn split_children(body: &Value) -> (Value, Option<&Vec<Value>>) {
    match body {
        Value::Mapping(m) => {
            let children = match m.get("children") {
                Some(Value::Sequence(c)) => Some(c),
                _ => None,
            };
            let head: Mapping = m
                .iter()
                .filter(|(k, v)| !(k.as_str() == Some("children") && matches!(v, Value::Sequence(_))))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect();
            (Value::Mapping(head), children)
        }
        other => (other.clone(), None),
    }
}

/// A name usable as a launch configuration.
fn valid_name(n: &str) -> bool {
    !n.is_empty() && !n.chars().any(|c| c.is_whitespace() || "=:$()".contains(c))
}

/// A `for_each` range that is not `FIRST..LAST` with integers, or has too many values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RangeError {
    #[error("range: expected FIRST..LAST with integers (e.g. 1..6), got '{text}'")]
    NotARange { text: String },
    #[error("range {first}..{last} has {count} values, above the limit of {MAX_FOR_EACH_VALUES} per for_each")]
    TooMany { first: i64, last: i64, count: u128 },
}

/// `FIRST..LAST` (integers, inclusive) → the values, at most [`MAX_FOR_EACH_VALUES`].
fn parse_range(s: &str) -> Result<Vec<String>, RangeError> {
    let bad = || RangeError::NotARange { text: s.to_string() };
    let (a, b) = s.trim().split_once("..").ok_or_else(bad)?;
    let (a, b): (i64, i64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    let count = if b < a { 0 } else { (b as i128 - a as i128 + 1) as u128 };
    if count > MAX_FOR_EACH_VALUES as u128 {
        return Err(RangeError::TooMany { first: a, last: b, count });
    }
    Ok((a..=b).take(count as usize).map(|i| i.to_string()).collect())
}

/// Normalises `ns` against the pushed namespace `base` (ROS rules: absolute replaces, relative appends).
fn join_ns(base: &str, ns: &str) -> String {
    let joined = if ns.starts_with('/') { ns.to_string() } else { format!("{base}/{ns}") };
    let parts: Vec<&str> = joined.split('/').filter(|p| !p.is_empty()).collect();
    format!("/{}", parts.join("/"))
}

fn single_key(v: &Value) -> Option<(&str, &Value)> {
    match v {
        Value::Mapping(m) if m.len() == 1 => {
            let (k, body) = m.iter().next()?;
            Some((k.as_str()?, body))
        }
        _ => None,
    }
}

/// Why a `param` value cannot be passed as `-p name:=VALUE`.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ParamValueError {
    #[error(transparent)]
    Subst(#[from] SubstError),
    #[error("nested lists/maps are not supported")]
    Nested,
    /// The rendering passed the limit at item `item` (0-based) of `items`.
    #[error("the list is longer than {MAX_VALUE_BYTES} bytes (at item {item} of {items})")]
    TooLong { item: usize, items: usize },
    /// `found` is the YAML kind ("a map").
    #[error("a parameter value must be a boolean, number, string or list, found {found}")]
    NotScalar { found: &'static str },
}

/// Renders a parameter value as `ros2 run ... -p name:=VALUE` expects it.
fn render_param(v: &Value, ctx: &Ctx) -> Result<String, ParamValueError> {
    match v {
        Value::Bool(b) => Ok(b.to_string()),
        Value::Number(n) => Ok(n.to_string()),
        Value::String(s) => Ok(subst_text(s, ctx)?),
        Value::Sequence(items) => {
            let mut out = String::from("[");
            for (k, i) in items.iter().enumerate() {
                let part = match i {
                    Value::Sequence(_) | Value::Mapping(_) => Err(ParamValueError::Nested),
                    other => render_param(other, ctx),
                }?;
                if k > 0 {
                    out.push_str(", ");
                }
                out.push_str(&part);
                if out.len() > MAX_VALUE_BYTES {
                    return Err(ParamValueError::TooLong { item: k, items: items.len() });
                }
            }
            out.push(']');
            Ok(out)
        }
        other => Err(ParamValueError::NotScalar { found: kind(other) }),
    }
}

/// A boolean field that is not true/false/1/0; `value` is the text trimmed and lowercased.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: expected true/false/1/0, got '{value}'")]
pub struct BoolError {
    pub field: String,
    pub value: String,
}

fn parse_bool(field: &str, s: &str) -> Result<bool, BoolError> {
    match s.trim().to_ascii_lowercase().as_str() {
        "true" | "1" => Ok(true),
        "false" | "0" => Ok(false),
        other => Err(BoolError { field: field.to_string(), value: other.to_string() }),
    }
}

/// Collects the names of all `arg` entries, in every group, whatever the conditions.
pub(super) fn declared_args(entries: &[Value], out: &mut Vec<String>) {
    for e in entries {
        match single_key(e) {
            Some(("arg", Value::Mapping(m))) => {
                if let Some(Value::String(n)) = m.get("name") {
                    if !out.contains(n) {
                        out.push(n.clone());
                    }
                }
            }
            Some(("group", Value::Sequence(c))) => declared_args(c, out),
            Some(("group" | "for_each", Value::Mapping(m))) => {
                if let Some(Value::Sequence(c)) = m.get("children") {
                    declared_args(c, out)
                }
            }
            _ => {}
        }
    }
}

impl<'a> Walker<'a> {
    pub(super) fn new(file: &'a Path, env: &'a dyn Fn(&str) -> Option<String>) -> Self {
        let dir = match file.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => ".".into(),
        };
        let dir = std::fs::canonicalize(&dir).unwrap_or(dir).display().to_string();
        Walker {
            file,
            dir,
            env,
            nodes: Vec::new(),
            labels: BTreeSet::new(),
            args: Vec::new(),
            configs: RefCell::new(BTreeMap::new()),
            entries: 0,
            expanded: Cell::new(0),
        }
    }

    /// Counts `bytes` of substituted text against [`MAX_EXPANDED_BYTES`].
    fn spend(&self, path: &str, bytes: usize) -> Result<()> {
        let total = self.expanded.get().saturating_add(bytes);
        self.expanded.set(total);
        if total > MAX_EXPANDED_BYTES {
            return Err(self.err(
                path,
                format!(
                    "the spec expands to more than {MAX_EXPANDED_BYTES} bytes of substituted text ({total} so far): \
                     too many for_each values or too large values"
                ),
            ));
        }
        Ok(())
    }

    fn err(&self, path: &str, msg: impl std::fmt::Display) -> anyhow::Error {
        anyhow!("{}: {path}: {msg}", self.file.display())
    }

    fn typed<T: DeserializeOwned>(&self, path: &str, v: &Value) -> Result<T> {
        serde_norway::from_value(v.clone()).map_err(|e| self.err(path, e))
    }

    pub(super) fn top(&mut self, doc: &Value, cli: &[(String, String)]) -> Result<LaunchPlan> {
        let entries = match doc {
            Value::Mapping(m) => {
                for k in m.keys() {
                    if k.as_str() != Some("launch") {
                        bail!(
                            "{}: unknown top-level key `{}` (a spec is a map with the single key `launch`)",
                            self.file.display(),
                            serde_norway::to_string(k).unwrap_or_default().trim()
                        );
                    }
                }
                match m.get("launch") {
                    Some(Value::Sequence(s)) => s,
                    Some(other) => {
                        bail!("{}: `launch` must be a list of entries, found {}", self.file.display(), kind(other))
                    }
                    None => bail!("{}: missing the top-level key `launch`", self.file.display()),
                }
            }
            other => {
                bail!("{}: a spec must be a map with the key `launch`, found {}", self.file.display(), kind(other))
            }
        };
        let mut declared = Vec::new();
        declared_args(entries, &mut declared);
        for (name, _) in cli {
            if !declared.contains(name) {
                bail!(
                    "unknown launch argument '{name}' given on the command line; {} declares: {}",
                    self.file.display(),
                    if declared.is_empty() { "no arguments".to_string() } else { declared.join(", ") }
                );
            }
        }
        for (name, value) in cli {
            if value.len() > MAX_VALUE_BYTES {
                bail!(
                    "launch argument '{name}' given on the command line is {} bytes, above the limit of \
                     {MAX_VALUE_BYTES} bytes per value",
                    value.len()
                );
            }
        }
        let vars = cli.iter().map(|(k, v)| (Rc::from(k.as_str()), Rc::from(v.as_str()))).collect();
        let mut scope = Scope { vars, ..Scope::default() };
        self.walk(entries, "launch", &mut scope)?;
        Ok(LaunchPlan {
            file: self.file.to_path_buf(),
            args: std::mem::take(&mut self.args),
            nodes: std::mem::take(&mut self.nodes),
        })
    }

    fn ctx<'s>(&'s self, scope: &'s Scope) -> Ctx<'s> {
        Ctx { scope, env: self.env, dir: &self.dir, configs: &self.configs }
    }

    fn text(&self, path: &str, field: &str, scope: &Scope, t: &Text) -> Result<String> {
        let v = subst_text(&t.0, &self.ctx(scope)).map_err(|e| self.err(path, format!("{field}: {e}")))?;
        self.spend(path, t.0.len() + v.len())?;
        Ok(v)
    }

    /// Splits and substitutes a command line (`args`, `ros_args`, `for_each.values`).
    fn words(&self, path: &str, field: &str, scope: &Scope, t: &Option<Text>) -> Result<Vec<String>> {
        let Some(t) = t else { return Ok(Vec::new()) };
        let w = subst_words(&t.0, &self.ctx(scope)).map_err(|e| self.err(path, format!("{field}: {e}")))?;
        self.spend(path, t.0.len() + w.iter().map(String::len).sum::<usize>())?;
        Ok(w)
    }

    /// Evaluates `if` / `unless`.
    fn enabled(&self, path: &str, scope: &Scope, if_: &Option<Text>, unless: &Option<Text>) -> Result<bool> {
        let mut on = true;
        if let Some(t) = if_ {
            on &= parse_bool("if", &self.text(path, "if", scope, t)?).map_err(|e| self.err(path, e))?;
        }
        if let Some(t) = unless {
            on &= !parse_bool("unless", &self.text(path, "unless", scope, t)?).map_err(|e| self.err(path, e))?;
        }
        Ok(on)
    }

    fn walk(&mut self, entries: &[Value], path: &str, scope: &mut Scope) -> Result<()> {
        for (i, e) in entries.iter().enumerate() {
            let p = format!("{path}[{i}]");
            self.entries += 1;
            if self.entries > MAX_ENTRIES {
                return Err(self.err(
                    &p,
                    format!("more than {MAX_ENTRIES} entries to walk (for_each bodies count once per value)"),
                ));
            }
            let Some((key, body)) = single_key(e) else {
                return Err(self
                    .err(&p, format!("expected an entry like `node: {{...}}` (one of {ENTRIES}), found {}", kind(e))));
            };
            let p = format!("{p}.{key}");
            match key {
                "arg" => {
                    let a: ArgEntry = self.typed(&p, body)?;
                    let name = a.name.0.clone();
                    let p = format!("{p} '{name}'");
                    if !scope.vars.contains_key(name.as_str()) {
                        match &a.default {
                            Some(d) => {
                                let v = self.text(&p, "default", scope, d)?;
                                scope.vars.insert(name.as_str().into(), v.into());
                            }
                            None => {
                                return Err(self.err(
                                    &p,
                                    format!(
                                        "launch argument '{name}' has no default and was not given; pass {name}:=VALUE"
                                    ),
                                ))
                            }
                        }
                    }
                    if !self.args.iter().any(|(n, _)| n == &name) {
                        self.args.push((name.clone(), scope.vars[name.as_str()].to_string()));
                    }
                }
                "let" => {
                    let nv: NameValue = self.typed(&p, body)?;
                    let v = self.text(&p, "value", scope, &nv.value)?;
                    if !valid_name(&nv.name.0) {
                        return Err(
                            self.err(&p, format!("name: '{}' is not a valid launch configuration name", nv.name.0))
                        );
                    }
                    scope.vars.insert(nv.name.0.as_str().into(), v.into());
                }
                "set_env" => {
                    let nv: NameValue = self.typed(&p, body)?;
                    let v = self.text(&p, "value", scope, &nv.value)?;
                    let name = self.text(&p, "name", scope, &nv.name)?;
                    set_env(&mut scope.env, name, Some(v));
                }
                "unset_env" => {
                    let n: NameOnly = self.typed(&p, body)?;
                    let name = self.text(&p, "name", scope, &n.name)?;
                    set_env(&mut scope.env, name, None);
                }
                "push-ros-namespace" | "push_ros_namespace" => {
                    let n: PushNs = self.typed(&p, body)?;
                    let ns = self.text(&p, "namespace", scope, &n.namespace)?;
                    scope.ns = join_ns(&scope.ns, &ns);
                }
                "node" => {
                    let n: NodeEntry = self.typed(&p, body)?;
                    self.node(&p, scope, n)?;
                }
                "group" => {
                    let (head, children) = match body {
                        Value::Sequence(c) => (GroupHead { scoped: None, if_: None, unless: None }, c),
                        _ => {
                            let (head, children) = split_children(body);
                            let head: GroupHead = self.typed(&p, &head)?;
                            let children =
                                children.ok_or_else(|| self.err(&p, "missing `children` (a list of entries)"))?;
                            (head, children)
                        }
                    };
                    if !self.enabled(&p, scope, &head.if_, &head.unless)? {
                        continue;
                    }
                    let scoped = match &head.scoped {
                        Some(t) => {
                            parse_bool("scoped", &self.text(&p, "scoped", scope, t)?).map_err(|e| self.err(&p, e))?
                        }
                        None => true,
                    };
                    if scoped {
                        let mut inner = scope.clone();
                        self.walk(children, &p, &mut inner)?;
                    } else {
                        self.walk(children, &p, scope)?;
                    }
                }
                "for_each" => self.for_each(&p, scope, body)?,
                "include" => return Err(self.err(&p, "`include` is not supported by swarm launch")),
                other => return Err(self.err(&p, format!("unknown entry `{other}` (supported: {ENTRIES})"))),
            }
        }
        Ok(())
    }

    /// `for_each`: the children once per value, each time in a scope of their own with `var` set.
    fn for_each(&mut self, p: &str, scope: &Scope, body: &Value) -> Result<()> {
        let (head, children) = split_children(body);
        let head: ForEachHead = self.typed(p, &head)?;
        let children = children.ok_or_else(|| self.err(p, "missing `children` (a list of entries)"))?;
        if !valid_name(&head.var.0) {
            return Err(self.err(p, format!("var: '{}' is not a valid launch configuration name", head.var.0)));
        }
        if !self.enabled(p, scope, &head.if_, &head.unless)? {
            return Ok(());
        }
        let values = match (&head.range, &head.values) {
            (Some(r), None) => parse_range(&self.text(p, "range", scope, r)?).map_err(|e| self.err(p, e))?,
            (None, Some(_)) => self.words(p, "values", scope, &head.values)?,
            _ => return Err(self.err(p, "give exactly one of `range` (FIRST..LAST) and `values` (words)")),
        };
        if values.len() > MAX_FOR_EACH_VALUES {
            return Err(self.err(
                p,
                format!("values: {} values, above the limit of {MAX_FOR_EACH_VALUES} per for_each", values.len()),
            ));
        }
        // Estimate the work before doing it.
        let n = values.len();
        let entries = n.saturating_mul(entry_count(children));
        if self.entries.saturating_add(entries) > MAX_ENTRIES {
            return Err(self.err(
                p,
                format!(
                    "{n} values × {} entries = {entries} entries to walk, above the limit of {MAX_ENTRIES} \
                     ({} walked before)",
                    entry_count(children),
                    self.entries
                ),
            ));
        }
        let size: usize = children.iter().map(yaml_size).sum();
        let bytes = n.saturating_mul(size);
        if self.expanded.get().saturating_add(bytes) > MAX_EXPANDED_BYTES {
            return Err(self.err(
                p,
                format!(
                    "{n} values × ~{size} bytes of children ≈ {bytes} bytes of text to substitute, above the limit \
                     of {MAX_EXPANDED_BYTES} ({} before)",
                    self.expanded.get()
                ),
            ));
        }
        let var = head.var.0;
        for v in values {
            let mut inner = scope.clone();
            let ip = format!("{p}({var}={v})");
            inner.vars.insert(var.as_str().into(), v.into());
            self.walk(children, &ip, &mut inner)?;
        }
        Ok(())
    }

    /// `respawn`, `respawn_delay`, `respawn_max_retries`, `on_exit` and `exit_on_done` of a node.
    fn policy(&self, p: &str, scope: &Scope, n: &NodeEntry) -> Result<Policy> {
        let opt = |field: &str, t: &Option<Text>| t.as_ref().map(|t| self.text(p, field, scope, t)).transpose();
        let flag = |field: &str, t: &Option<Text>| -> Result<Option<bool>> {
            opt(field, t)?.map(|v| parse_bool(field, &v).map_err(|e| self.err(p, e))).transpose()
        };
        let respawn = flag("respawn", &n.respawn)?.unwrap_or(false);
        let respawn_delay = match opt("respawn_delay", &n.respawn_delay)? {
            None => Duration::ZERO,
            Some(v) => {
                let s: f64 = v
                    .trim()
                    .parse()
                    .map_err(|_| self.err(p, format!("respawn_delay: expected seconds (a number ≥ 0), got '{v}'")))?;
                if !(s.is_finite() && (0.0..=MAX_RESPAWN_DELAY_S).contains(&s)) {
                    return Err(self.err(
                        p,
                        format!("respawn_delay: expected seconds from 0 to {MAX_RESPAWN_DELAY_S}, got '{v}'"),
                    ));
                }
                Duration::from_secs_f64(s)
            }
        };
        let respawn_max_retries = match opt("respawn_max_retries", &n.respawn_max_retries)? {
            None => None,
            Some(v) => {
                let r: i64 = v.trim().parse().map_err(|_| {
                    self.err(p, format!("respawn_max_retries: expected an integer (negative: no limit), got '{v}'"))
                })?;
                (r >= 0).then(|| u32::try_from(r).unwrap_or(u32::MAX))
            }
        };
        let on_exit = match opt("on_exit", &n.on_exit)? {
            None => None,
            Some(v) if v.trim() == "shutdown" => Some(OnExit::Shutdown),
            Some(v) => {
                return Err(self.err(p, format!("on_exit: expected shutdown (the only action supported), got '{v}'")))
            }
        };
        let on_exit = match (on_exit, flag("exit_on_done", &n.exit_on_done)?) {
            (Some(_), Some(_)) => {
                return Err(self.err(p, "give on_exit: shutdown or its synonym exit_on_done: true, not both"))
            }
            (Some(o), None) => o,
            (None, Some(true)) => OnExit::Shutdown,
            (None, Some(false) | None) => OnExit::Continue,
        };
        if respawn && on_exit == OnExit::Shutdown {
            return Err(self.err(
                p,
                "respawn: true and on_exit: shutdown exclude each other (a node whose exit ends the launch is \
                 not started again)",
            ));
        }
        Ok(Policy { respawn, respawn_delay, respawn_max_retries, on_exit })
    }

    fn node(&mut self, p: &str, scope: &Scope, n: NodeEntry) -> Result<()> {
        let exec = self.text(p, "exec", scope, &n.exec)?;
        let name = match &n.name {
            Some(t) => Some(self.text(p, "name", scope, t)?).filter(|s| !s.is_empty()),
            None => None,
        };
        let p = &match &name {
            Some(nm) => format!("{p} (name '{nm}', exec '{exec}')"),
            None => format!("{p} (exec '{exec}')"),
        };
        if !self.enabled(p, scope, &n.if_, &n.unless)? {
            return Ok(());
        }
        if exec.trim().is_empty() {
            return Err(self.err(p, "exec: empty"));
        }
        if self.nodes.len() >= MAX_NODES {
            return Err(self.err(p, format!("more than {MAX_NODES} nodes")));
        }
        let opt = |field: &str, t: &Option<Text>| t.as_ref().map(|t| self.text(p, field, scope, t)).transpose();
        let pkg = opt("pkg", &n.pkg)?;
        let own_ns = opt("namespace", &n.namespace)?;
        if let Some(o) = opt("output", &n.output)? {
            if !matches!(o.as_str(), "screen" | "log" | "both") {
                return Err(self.err(p, format!("output: expected screen, log or both, got '{o}'")));
            }
        }
        let ctx = self.ctx(scope);
        let mut argv = self.words(p, "args", scope, &n.args)?;
        let ros_args = self.words(p, "ros_args", scope, &n.ros_args)?;
        let namespace = match (&own_ns, scope.ns.is_empty()) {
            (Some(ns), _) => Some(join_ns(&scope.ns, ns)),
            (None, false) => Some(scope.ns.clone()),
            (None, true) => None,
        };
        let mut ros = Vec::new();
        if let Some(nm) = &name {
            ros.extend(["-r".to_string(), format!("__node:={nm}")]);
        }
        if let Some(ns) = &namespace {
            ros.extend(["-r".to_string(), format!("__ns:={ns}")]);
        }
        for (j, prm) in n.param.iter().enumerate() {
            let pp = format!("{p}.param[{j}]");
            let k = self.text(&pp, "name", scope, &prm.name)?;
            let v = render_param(&prm.value, &ctx).map_err(|e| self.err(&pp, format!("value: {e}")))?;
            self.spend(&pp, v.len())?;
            ros.extend(["-p".to_string(), format!("{k}:={v}")]);
        }
        for (j, r) in n.remap.iter().enumerate() {
            let rp = format!("{p}.remap[{j}]");
            let from = self.text(&rp, "from", scope, &r.from)?;
            let to = self.text(&rp, "to", scope, &r.to)?;
            ros.extend(["-r".to_string(), format!("{from}:={to}")]);
        }
        ros.extend(ros_args);
        if !ros.is_empty() {
            argv.push("--ros-args".to_string());
            argv.extend(ros);
        }
        let mut env = scope.env.clone();
        for (j, e) in n.env.iter().enumerate() {
            let ep = format!("{p}.env[{j}]");
            let k = self.text(&ep, "name", scope, &e.name)?;
            let v = self.text(&ep, "value", scope, &e.value)?;
            set_env(&mut env, k, Some(v));
        }
        let policy = self.policy(p, scope, &n)?;
        let base = name.clone().unwrap_or_else(|| {
            Path::new(&exec).file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_else(|| exec.clone())
        });
        let mut label = base.clone();
        let mut k = 2;
        while self.labels.contains(&label) {
            label = format!("{base}-{k}");
            k += 1;
        }
        self.labels.insert(label.clone());
        self.nodes.push(NodeProc {
            label,
            entry: p.split(" (").next().unwrap_or(p).to_string(),
            pkg,
            exec,
            name,
            namespace,
            args: argv,
            env,
            policy,
        });
        Ok(())
    }
}

fn set_env(env: &mut Vec<(String, Option<String>)>, k: String, v: Option<String>) {
    match env.iter_mut().find(|(n, _)| *n == k) {
        Some(slot) => slot.1 = v,
        None => env.push((k, v)),
    }
}

#[cfg(test)]
mod tests {
    use super::join_ns;

    #[test]
    fn value_depth() {
        let v: serde_norway::Value = serde_norway::from_str("launch:\n- node: { param: [[1]] }\n").unwrap();
        assert_eq!(super::check_depth(&v, 5), Ok(()));
        assert_eq!(
            super::check_depth(&v, 4).unwrap_err().to_string(),
            "launch[0].node.param[0]: YAML nested more than 4 levels deep"
        );
    }

    #[test]
    fn namespaces() {
        assert_eq!(join_ns("", "robot_1"), "/robot_1");
        assert_eq!(join_ns("/a", "b/"), "/a/b");
        assert_eq!(join_ns("/a", "/b"), "/b");
        assert_eq!(join_ns("/a", "/"), "/");
        assert_eq!(join_ns("", "/"), "/");
    }
}
