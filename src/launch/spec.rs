//! The spec walker: YAML → validated [`LaunchPlan`](super::LaunchPlan). Every entry is checked, every
//! substitution evaluated, before anything is started.

use super::subst::{subst_text, subst_words, Lookup};
use super::{LaunchPlan, NodeProc};
use anyhow::{anyhow, bail, Result};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_yaml::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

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
    #[serde(rename = "if")]
    if_: Option<Text>,
    unless: Option<Text>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GroupEntry {
    scoped: Option<Text>,
    #[serde(rename = "if")]
    if_: Option<Text>,
    unless: Option<Text>,
    children: Vec<Value>,
}

const ENTRIES: &str = "arg, let, set_env, unset_env, push-ros-namespace, node, group";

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
    vars: BTreeMap<String, String>,
    /// `set_env` (Some) / `unset_env` (None) in order of the keys' first appearance.
    env: Vec<(String, Option<String>)>,
    /// The pushed namespace, absolute ("" = none pushed).
    ns: String,
}

struct Ctx<'a> {
    scope: &'a Scope,
    env: &'a dyn Fn(&str) -> Option<String>,
    dir: &'a str,
}

impl Lookup for Ctx<'_> {
    fn var(&self, name: &str) -> Option<String> {
        self.scope.vars.get(name).cloned()
    }
    fn var_names(&self) -> Vec<String> {
        self.scope.vars.keys().cloned().collect()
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
}

pub(super) struct Walker<'a> {
    file: &'a Path,
    dir: String,
    env: &'a dyn Fn(&str) -> Option<String>,
    nodes: Vec<NodeProc>,
    labels: BTreeSet<String>,
    /// Declared args with their resolved values, in declaration order (first declaration wins).
    args: Vec<(String, String)>,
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

/// Renders a parameter value as `ros2 run ... -p name:=VALUE` expects it.
fn render_param(v: &Value, ctx: &Ctx) -> Result<String, String> {
    match v {
        Value::Bool(b) => Ok(b.to_string()),
        Value::Number(n) => Ok(n.to_string()),
        Value::String(s) => subst_text(s, ctx),
        Value::Sequence(items) => {
            let parts = items
                .iter()
                .map(|i| match i {
                    Value::Sequence(_) | Value::Mapping(_) => Err("nested lists/maps are not supported".to_string()),
                    other => render_param(other, ctx),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(format!("[{}]", parts.join(", ")))
        }
        other => Err(format!("a parameter value must be a boolean, number, string or list, found {}", kind(other))),
    }
}

fn parse_bool(field: &str, s: &str) -> Result<bool, String> {
    match s.trim().to_ascii_lowercase().as_str() {
        "true" | "1" => Ok(true),
        "false" | "0" => Ok(false),
        other => Err(format!("{field}: expected true/false/1/0, got '{other}'")),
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
            Some(("group", Value::Mapping(m))) => {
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
        Walker { file, dir, env, nodes: Vec::new(), labels: BTreeSet::new(), args: Vec::new() }
    }

    fn err(&self, path: &str, msg: impl std::fmt::Display) -> anyhow::Error {
        anyhow!("{}: {path}: {msg}", self.file.display())
    }

    fn typed<T: DeserializeOwned>(&self, path: &str, v: &Value) -> Result<T> {
        serde_yaml::from_value(v.clone()).map_err(|e| self.err(path, e))
    }

    pub(super) fn top(&mut self, doc: &Value, cli: &[(String, String)]) -> Result<LaunchPlan> {
        let entries = match doc {
            Value::Mapping(m) => {
                for k in m.keys() {
                    if k.as_str() != Some("launch") {
                        bail!(
                            "{}: unknown top-level key `{}` (a spec is a map with the single key `launch`)",
                            self.file.display(),
                            serde_yaml::to_string(k).unwrap_or_default().trim()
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
        let mut scope = Scope { vars: cli.iter().cloned().collect(), ..Scope::default() };
        self.walk(entries, "launch", &mut scope)?;
        Ok(LaunchPlan {
            file: self.file.to_path_buf(),
            args: std::mem::take(&mut self.args),
            nodes: std::mem::take(&mut self.nodes),
        })
    }

    fn ctx<'s>(&'s self, scope: &'s Scope) -> Ctx<'s> {
        Ctx { scope, env: self.env, dir: &self.dir }
    }

    fn text(&self, path: &str, field: &str, scope: &Scope, t: &Text) -> Result<String> {
        subst_text(&t.0, &self.ctx(scope)).map_err(|e| self.err(path, format!("{field}: {e}")))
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
                    if !scope.vars.contains_key(&name) {
                        match &a.default {
                            Some(d) => {
                                let v = self.text(&p, "default", scope, d)?;
                                scope.vars.insert(name.clone(), v);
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
                        self.args.push((name.clone(), scope.vars[&name].clone()));
                    }
                }
                "let" => {
                    let nv: NameValue = self.typed(&p, body)?;
                    let v = self.text(&p, "value", scope, &nv.value)?;
                    scope.vars.insert(nv.name.0, v);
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
                    let g: GroupEntry = match body {
                        Value::Sequence(c) => GroupEntry { scoped: None, if_: None, unless: None, children: c.clone() },
                        _ => self.typed(&p, body)?,
                    };
                    if !self.enabled(&p, scope, &g.if_, &g.unless)? {
                        continue;
                    }
                    let scoped = match &g.scoped {
                        Some(t) => {
                            parse_bool("scoped", &self.text(&p, "scoped", scope, t)?).map_err(|e| self.err(&p, e))?
                        }
                        None => true,
                    };
                    if scoped {
                        let mut inner = scope.clone();
                        self.walk(&g.children, &p, &mut inner)?;
                    } else {
                        self.walk(&g.children, &p, scope)?;
                    }
                }
                "include" => return Err(self.err(&p, "`include` is not supported by swarm launch")),
                other => return Err(self.err(&p, format!("unknown entry `{other}` (supported: {ENTRIES})"))),
            }
        }
        Ok(())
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
        let opt = |field: &str, t: &Option<Text>| t.as_ref().map(|t| self.text(p, field, scope, t)).transpose();
        let pkg = opt("pkg", &n.pkg)?;
        let own_ns = opt("namespace", &n.namespace)?;
        if let Some(o) = opt("output", &n.output)? {
            if !matches!(o.as_str(), "screen" | "log" | "both") {
                return Err(self.err(p, format!("output: expected screen, log or both, got '{o}'")));
            }
        }
        let ctx = self.ctx(scope);
        let words = |field: &str, t: &Option<Text>| -> Result<Vec<String>> {
            match t {
                Some(t) => subst_words(&t.0, &ctx).map_err(|e| self.err(p, format!("{field}: {e}"))),
                None => Ok(Vec::new()),
            }
        };
        let mut argv = words("args", &n.args)?;
        let ros_args = words("ros_args", &n.ros_args)?;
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
        let exit_on_done = match &n.exit_on_done {
            Some(t) => {
                parse_bool("exit_on_done", &self.text(p, "exit_on_done", scope, t)?).map_err(|e| self.err(p, e))?
            }
            None => false,
        };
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
            exit_on_done,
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
    fn namespaces() {
        assert_eq!(join_ns("", "robot_1"), "/robot_1");
        assert_eq!(join_ns("/a", "b/"), "/a/b");
        assert_eq!(join_ns("/a", "/b"), "/b");
        assert_eq!(join_ns("/a", "/"), "/");
        assert_eq!(join_ns("", "/"), "/");
    }
}
