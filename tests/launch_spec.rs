//! `swarm launch` spec parsing: argv per node, substitutions, namespaces, `for_each`, the paper and
//! demo specs, the validation errors, the resource bounds, and a fuzz test of the parser.
//!
//! The fuzz test runs a short number of cases; a longer run: `PROPTEST_CASES=20000 cargo test --test
//! launch_spec fuzz`.

use coverage_swarm::launch::supervise::{OnExit, Policy};
use coverage_swarm::launch::{
    parse_bytes, parse_cli_args, parse_str, resolve_programs, LaunchPlan, NodeProc, MAX_ENTRIES, MAX_EXPANDED_BYTES,
    MAX_NODES, MAX_SPEC_BYTES, MAX_SUBST_DEPTH, MAX_VALUE_BYTES, MAX_YAML_DEPTH,
};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/launch").join(name)
}

fn env(k: &str) -> Option<String> {
    (k == "HOME_FOR_TEST").then(|| "/h".to_string())
}

fn plan(name: &str, cli: &[&str]) -> anyhow::Result<LaunchPlan> {
    let f = fixture(name);
    let text = std::fs::read_to_string(&f).unwrap();
    let cli = parse_cli_args(&cli.iter().map(|s| s.to_string()).collect::<Vec<_>>())?;
    parse_str(&text, &f, &cli, &env)
}

fn inline(text: &str, cli: &[&str]) -> anyhow::Result<LaunchPlan> {
    let cli = parse_cli_args(&cli.iter().map(|s| s.to_string()).collect::<Vec<_>>())?;
    parse_str(text, Path::new("inline.yaml"), &cli, &env)
}

fn err(r: anyhow::Result<LaunchPlan>) -> String {
    format!("{:#}", r.expect_err("expected an error"))
}

fn v(s: &[&str]) -> Vec<String> {
    s.iter().map(|s| s.to_string()).collect()
}

fn some_env(pairs: &[(&str, &str)]) -> Vec<(String, Option<String>)> {
    pairs.iter().map(|(k, v)| (k.to_string(), Some(v.to_string()))).collect()
}

fn node<'a>(p: &'a LaunchPlan, label: &str) -> &'a NodeProc {
    p.nodes.iter().find(|n| n.label == label).unwrap_or_else(|| panic!("no node '{label}' in {:?}", labels(p)))
}

fn labels(p: &LaunchPlan) -> Vec<&str> {
    p.nodes.iter().map(|n| n.label.as_str()).collect()
}

#[test]
fn full_spec_gives_the_expected_argv_per_node() {
    let p = plan("full.yaml", &["config:=c.yaml", "regions:=6"]).unwrap();
    assert_eq!(
        labels(&p),
        [
            "swarm_sim",
            "coverage_controller",
            "density_server",
            "density_server-2",
            "coverage_controller-2",
            "task_allocator"
        ]
    );
    assert_eq!(
        p.args,
        vec![
            ("scenario".to_string(), "clustered-heterogeneous".to_string()),
            ("regions".to_string(), "6".to_string()),
            ("config".to_string(), "c.yaml".to_string()),
            ("with_extra".to_string(), "false".to_string()),
        ]
    );

    let sim = node(&p, "swarm_sim");
    assert_eq!(sim.exec, "swarm_sim");
    assert_eq!(sim.pkg.as_deref(), Some("coverage_swarm"));
    assert_eq!(sim.name.as_deref(), Some("swarm_sim"));
    assert_eq!(sim.namespace.as_deref(), Some("/"));
    assert_eq!(sim.entry, "launch[6].node");
    assert_eq!(sim.policy.on_exit, OnExit::Shutdown, "exit_on_done: true is on_exit: shutdown");
    assert_eq!(
        sim.args,
        v(&[
            "--config",
            "c.yaml",
            "--scenario",
            "clustered-heterogeneous",
            "--regions",
            "6",
            "--label",
            "two words",
            "--home",
            "/h",
            "--ros-args",
            "-r",
            "__node:=swarm_sim",
            "-r",
            "__ns:=/",
            "-p",
            "use_sim_time:=true",
            "-p",
            "rate_hz:=20",
            "-p",
            "gain:=0.5",
            "-p",
            "frame:=map",
            "-p",
            "ids:=[1, 2, 3]",
        ])
    );
    assert_eq!(sim.env, some_env(&[("SWARM_TAG", "run-6")]));

    let c1 = node(&p, "coverage_controller");
    assert_eq!(c1.policy, Policy::default());
    assert_eq!(c1.entry, "launch[7].group[1].node");
    assert_eq!(c1.namespace.as_deref(), Some("/robot_1"));
    assert_eq!(
        c1.args,
        v(&[
            "--robot",
            "1",
            "--tag",
            "run-6",
            "--ros-args",
            "-r",
            "__node:=coverage_controller",
            "-r",
            "__ns:=/robot_1",
            "-r",
            "/targets:=/swarm/targets",
        ])
    );
    assert_eq!(c1.env, some_env(&[("SWARM_TAG", "run-6"), ("RUST_LOG", "debug")]));

    // Nested push: /robot_1/inner; no name → labelled by exec; double quotes keep the substitution inside
    // one word, a backslash escapes the space.
    let d1 = node(&p, "density_server");
    assert_eq!(d1.name, None);
    assert_eq!(d1.args, v(&["q clustered-heterogeneous", "a b", "--ros-args", "-r", "__ns:=/robot_1/inner"]));
    // An absolute node namespace replaces the pushed one; ros_args go last.
    let d2 = node(&p, "density_server-2");
    assert_eq!(d2.args, v(&["--ros-args", "-r", "__ns:=/abs", "--log-level", "warn"]));
    let c2 = node(&p, "coverage_controller-2");
    assert_eq!(
        c2.args,
        v(&["--robot", "2", "--ros-args", "-r", "__node:=coverage_controller", "-r", "__ns:=/robot_2"])
    );
    // `scoped: false` let the push of robot_2 leak out of its group; `unless: false` keeps the node,
    // `if: false` dropped the other.
    let t = node(&p, "task_allocator");
    assert_eq!(t.args, v(&["--ros-args", "-r", "__ns:=/robot_2"]));
    assert_eq!(t.env, some_env(&[("SWARM_TAG", "run-6")]));
}

#[test]
fn defaults_apply_and_conditions_follow_args() {
    let p = plan("full.yaml", &["config:=x", "with_extra:=true"]).unwrap();
    assert_eq!(node(&p, "swarm_sim").args[5], "3");
    assert_eq!(node(&p, "swarm_sim").env, some_env(&[("SWARM_TAG", "run-3")]));
    // with_extra:=true: the `if` node is in (no args at all), the `unless` one is out.
    let t: Vec<_> = p.nodes.iter().filter(|n| n.exec == "task_allocator").collect();
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].entry, "launch[9].node");
}

#[test]
fn env_default_is_used_when_unset() {
    let f = fixture("full.yaml");
    let text = std::fs::read_to_string(&f).unwrap();
    let p = parse_str(&text, &f, &parse_cli_args(&v(&["config:=x"])).unwrap(), &|_| None).unwrap();
    assert_eq!(node(&p, "swarm_sim").args[9], "/nowhere");
}

#[test]
fn unknown_key_is_an_error_naming_file_entry_and_key() {
    let e = err(plan("unknown_key.yaml", &[]));
    assert!(e.contains("unknown_key.yaml"), "{e}");
    assert!(e.contains("launch[1].group[0].node"), "{e}");
    assert!(e.contains("unknown field `required`"), "{e}");
}

#[test]
fn undefined_var_is_an_error_naming_file_entry_and_arg() {
    let e = err(plan("undefined_var.yaml", &[]));
    assert!(e.contains("undefined_var.yaml"), "{e}");
    assert!(e.contains("launch[1].node (name 'sim'"), "{e}");
    assert!(e.contains("undefined launch argument 'scenario'"), "{e}");
}

#[test]
fn missing_required_arg_is_an_error() {
    let e = err(plan("required_arg.yaml", &[]));
    assert!(e.contains("required_arg.yaml: launch[0].arg 'config'"), "{e}");
    assert!(e.contains("pass config:=VALUE"), "{e}");
    // Given on the command line, it is fine.
    let p = plan("required_arg.yaml", &["config:=/tmp/c.yaml"]).unwrap();
    assert_eq!(p.nodes[0].args, v(&["--config", "/tmp/c.yaml"]));
}

#[test]
fn unknown_cli_arg_lists_the_declared_ones() {
    let e = err(plan("full.yaml", &["config:=x", "scenaro:=uniform"]));
    assert!(e.contains("unknown launch argument 'scenaro'"), "{e}");
    assert!(e.contains("declares: scenario, regions, config, with_extra"), "{e}");
}

#[test]
fn bad_cli_syntax_is_an_error() {
    for bad in ["config=x", "config", ":=x", "a b:=c"] {
        let e = format!("{:#}", parse_cli_args(&v(&[bad])).expect_err(bad));
        assert!(e.contains("name:=value"), "{bad}: {e}");
    }
    let e = format!("{:#}", parse_cli_args(&v(&["a:=1", "a:=2"])).unwrap_err());
    assert!(e.contains("given twice"), "{e}");
    assert_eq!(
        parse_cli_args(&v(&["a:=", "b:=x:=y"])).unwrap(),
        vec![("a".into(), "".into()), ("b".into(), "x:=y".into())]
    );
}

#[test]
fn eval_is_rejected_clearly() {
    let e = err(plan("eval.yaml", &[]));
    assert!(e.contains("eval.yaml: launch[1].node"), "{e}");
    assert!(e.contains("`$(eval ...)` is not supported"), "{e}");
}

#[test]
fn quoting_in_args() {
    let p = inline(
        r#"
launch:
  - arg: { name: "who", default: "a b" }
  - node: { exec: "sh", args: "-c 'echo $0 \"$1\"; exec cat' $(var who) \"x $(var who)\" 'lit $(var who)' it\\'s \"\"" }
"#,
        &[],
    )
    .unwrap();
    assert_eq!(p.nodes[0].args, v(&["-c", "echo $0 \"$1\"; exec cat", "a b", "x a b", "lit $(var who)", "it's", ""]));
    let e = err(inline("launch:\n  - node: { exec: sh, args: \"-c 'oops\" }\n", &[]));
    assert!(e.contains("inline.yaml: launch[0].node (exec 'sh'): args: unterminated single quote"), "{e}");
}

#[test]
fn structural_errors() {
    let e = err(inline("launch:\n  - nodes: { exec: sh }\n", &[]));
    assert!(e.contains("launch[0].nodes: unknown entry `nodes`"), "{e}");
    let e = err(inline("launch:\n  - node: { exec: sh }\nextra: 1\n", &[]));
    assert!(e.contains("unknown top-level key `extra`"), "{e}");
    let e = err(inline("launch:\n  - node: { exec: sh }\n    arg: { name: x }\n", &[]));
    assert!(e.contains("launch[0]: expected an entry"), "{e}");
    let e = err(inline("launch:\n  - node: { exec: sh, param: [{ name: p, value: {a: 1} }] }\n", &[]));
    assert!(e.contains("launch[0].node (exec 'sh').param[0]: value:"), "{e}");
    let e = err(inline("launch:\n  - node: { exec: sh, output: file }\n", &[]));
    assert!(e.contains("output: expected screen, log or both"), "{e}");
    let e = err(inline("launch:\n  - include: { file: x.yaml }\n", &[]));
    assert!(e.contains("`include` is not supported"), "{e}");
    // Validation covers entries after the first node too.
    let e = err(inline("launch:\n  - node: { exec: sh }\n  - node: { exec: sh, args: \"$(var nope)\" }\n", &[]));
    assert!(e.contains("launch[1].node"), "{e}");
}

#[test]
fn supervision_keys_follow_ros2_launch() {
    let p = inline(
        r#"
launch:
  - arg: { name: "delay", default: "1.5" }
  - let: { name: "yes", value: "1" }
  - node: { exec: sh, name: plain }
  - node: { exec: sh, name: again, respawn: true, respawn_delay: "$(var delay)", respawn_max_retries: 3 }
  - node: { exec: sh, name: forever, respawn: "$(var yes)", respawn_max_retries: -1 }
  - node: { exec: sh, name: vital, on_exit: shutdown }
  - node: { exec: sh, name: old_spelling, exit_on_done: true }
  - node: { exec: sh, name: off, respawn: false, respawn_delay: 2 }
"#,
        &["delay:=0.25"],
    )
    .unwrap();
    let pol = |l: &str| node(&p, l).policy.clone();
    assert_eq!(pol("plain"), Policy::default());
    assert_eq!(pol("plain").on_exit, OnExit::Continue);
    assert_eq!(
        pol("again"),
        Policy {
            respawn: true,
            respawn_delay: Duration::from_millis(250),
            respawn_max_retries: Some(3),
            on_exit: OnExit::Continue
        }
    );
    assert_eq!(pol("forever"), Policy { respawn: true, ..Policy::default() }, "negative retries: no limit");
    assert_eq!(pol("vital"), Policy { on_exit: OnExit::Shutdown, ..Policy::default() });
    assert_eq!(pol("old_spelling"), pol("vital"), "exit_on_done: true is on_exit: shutdown");
    assert_eq!(pol("off"), Policy { respawn_delay: Duration::from_secs(2), ..Policy::default() });

    // Bad values name the entry and the key.
    for (body, want) in [
        ("respawn: maybe", "launch[0].node (exec 'sh'): respawn: expected true/false/1/0, got 'maybe'"),
        ("respawn: true, respawn_delay: -1", "respawn_delay: expected seconds from 0 to 86400, got '-1'"),
        ("respawn: true, respawn_delay: .nan", "respawn_delay: expected seconds (a number ≥ 0), got '.nan'"),
        ("respawn: true, respawn_delay: 1e300", "respawn_delay: expected seconds from 0 to 86400"),
        ("respawn: true, respawn_delay: soon", "respawn_delay: expected seconds (a number ≥ 0), got 'soon'"),
        ("respawn: true, respawn_max_retries: 1.5", "respawn_max_retries: expected an integer"),
        ("on_exit: restart", "on_exit: expected shutdown (the only action supported), got 'restart'"),
        ("on_exit: shutdown, exit_on_done: true", "give on_exit: shutdown or its synonym exit_on_done: true, not both"),
        ("on_exit: shutdown, respawn: true", "respawn: true and on_exit: shutdown exclude each other"),
        ("exit_on_done: true, respawn: 1", "respawn: true and on_exit: shutdown exclude each other"),
    ] {
        let e = err(inline(&format!("launch:\n  - node: {{ exec: sh, {body} }}\n"), &[]));
        assert!(e.contains(want), "{body}: {e}");
        assert!(e.contains("inline.yaml: launch[0].node"), "{body}: {e}");
    }
}

#[test]
fn dirname_is_the_spec_directory() {
    let p = plan("full.yaml", &["config:=$(dirname)/c.yaml"]).unwrap();
    // Command-line values are taken literally, not substituted.
    assert_eq!(node(&p, "swarm_sim").args[1], "$(dirname)/c.yaml");
    let f = fixture("x.yaml");
    let p = parse_str("launch:\n  - node: { exec: sh, args: \"$(dirname)/c.yaml\" }\n", &f, &[], &env).unwrap();
    let dir = std::fs::canonicalize(fixture("")).unwrap();
    assert_eq!(p.nodes[0].args, vec![format!("{}/c.yaml", dir.display())]);
}

#[test]
fn programs_are_found_in_order_and_missing_ones_named() {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("launch-resolve-{}", std::process::id()));
    let (d1, d2) = (base.join("one"), base.join("two"));
    for d in [&d1, &d2] {
        std::fs::create_dir_all(d).unwrap();
    }
    let mk = |p: &Path, exec: bool| {
        use std::os::unix::fs::PermissionsExt;
        std::fs::write(p, "#!/bin/sh\n").unwrap();
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(if exec { 0o755 } else { 0o644 })).unwrap();
    };
    mk(&d1.join("tool"), false); // not executable: skipped
    mk(&d2.join("tool"), true);
    mk(&d1.join("other"), true);
    mk(&d2.join("other"), true);
    let p = inline("launch:\n  - node: { exec: tool }\n  - node: { exec: other }\n", &[]).unwrap();
    assert_eq!(resolve_programs(&p, &[d1.clone(), d2.clone()]).unwrap(), vec![d2.join("tool"), d1.join("other")]);
    let p = inline("launch:\n  - node: { exec: swarm_sim, name: sim }\n", &[]).unwrap();
    let e = format!("{:#}", resolve_programs(&p, std::slice::from_ref(&d1)).unwrap_err());
    assert!(e.contains("inline.yaml: launch[0].node [sim]: executable 'swarm_sim' not found"), "{e}");
    let _ = std::fs::remove_dir_all(&base);
}

// ---- for_each ------------------------------------------------------------------------------------

#[test]
fn for_each_over_a_range_and_over_values() {
    let p = inline(
        r#"
launch:
  - arg: { name: "n", default: "3" }
  - let: { name: "outer", value: "o" }
  - for_each:
      var: "i"
      range: "1..$(var n)"
      children:
        - let: { name: "outer", value: "changed-$(var i)" }
        - node: { exec: "ctl", name: "c", namespace: "/robot_$(var i)", args: "--robot $(var i) $(var outer)" }
  - for_each:
      var: "w"
      values: "a 'b c' $(var outer)"
      children:
        - node: { exec: "w", args: "$(var w)" }
  - for_each: { var: "k", range: "5..4", children: [{ node: { exec: "never" } }] }
  - for_each: { var: "k", range: "1..2", if: "false", children: [{ node: { exec: "never" } }] }
  - node: { exec: "last", args: "$(var outer)" }
"#,
        &[],
    )
    .unwrap();
    assert_eq!(labels(&p), ["c", "c-2", "c-3", "w", "w-2", "w-3", "last"]);
    for i in 1..=3 {
        let c = &p.nodes[i - 1];
        assert_eq!(c.namespace.as_deref(), Some(format!("/robot_{i}").as_str()));
        assert_eq!(c.args[..3], v(&["--robot", &i.to_string(), &format!("changed-{i}")]));
        assert_eq!(c.entry, format!("launch[2].for_each(i={i})[1].node"));
    }
    // Each iteration is scoped: the `let` inside did not leak out; values are split like args.
    assert_eq!(p.nodes[3..6].iter().map(|n| n.args[0].as_str()).collect::<Vec<_>>(), ["a", "b c", "o"]);
    assert_eq!(p.nodes[6].args, v(&["o"]));
    // A `$(var i)` after the loop is undefined.
    let e = err(inline(
        "launch:\n  - for_each: { var: i, range: '1..1', children: [] }\n  - node: { exec: x, args: '$(var i)' }\n",
        &[],
    ));
    assert!(e.contains("launch[1].node (exec 'x'): args: word 1: undefined launch argument 'i'"), "{e}");
}

#[test]
fn for_each_errors_name_the_entry() {
    let cases: &[(&str, &str)] = &[
        ("{ var: i, range: '1..x', children: [] }", "launch[1].for_each: range: expected FIRST..LAST with integers"),
        ("{ var: i, range: '3', children: [] }", "got '3'"),
        ("{ var: i, children: [] }", "launch[1].for_each: give exactly one of `range`"),
        ("{ var: i, range: '1..2', values: 'a', children: [] }", "give exactly one of `range`"),
        ("{ var: 'a b', range: '1..2', children: [] }", "launch[1].for_each: var: 'a b' is not a valid"),
        ("{ var: i, range: '1..2' }", "launch[1].for_each: missing `children`"),
        ("{ var: i, range: '1..2', children: [], step: 2 }", "launch[1].for_each: unknown field `step`"),
        ("{ range: '1..2', children: [] }", "launch[1].for_each: missing field `var`"),
        ("{ var: i, range: '1..$(var nope)', children: [] }", "launch[1].for_each: range: undefined launch argument 'nope'"),
        ("{ var: i, range: '1..1000000000000', children: [] }", "range 1..1000000000000 has 1000000000000 values, above the limit of 1000"),
        ("{ var: i, range: '1..2', children: [{ node: { exec: x, args: '$(var i) $(var j)' } }] }", "launch[1].for_each(i=1)[0].node (exec 'x'): args: word 2: undefined launch argument 'j'"),
        ("{ var: i, range: '1..2', children: [{ for_each: { var: j, range: '1..$(var i)', children: [{ nodes: {} }] } }] }", "launch[1].for_each(i=1)[0].for_each(j=1)[0].nodes: unknown entry"),
    ];
    for (body, want) in cases {
        let e = err(inline(&format!("launch:\n  - arg: {{ name: a, default: x }}\n  - for_each: {body}\n"), &[]));
        assert!(e.contains(want), "{body}:\n  {e}\n  wanted: {want}");
    }
}

#[test]
fn args_inside_for_each_are_declared() {
    let p = inline("launch:\n  - for_each: { var: i, range: '1..2', children: [{ arg: { name: z, default: d } }, { node: { exec: x, args: '$(var z)' } }] }\n", &["z:=cli"]).unwrap();
    assert_eq!(p.nodes.iter().map(|n| n.args[0].as_str()).collect::<Vec<_>>(), ["cli", "cli"]);
}

// ---- the paper and demo specs ------------------------------------------------------------------

fn spec(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_specs").join(name)
}

/// The robots of `scenario` and `allocation.regions`, read from the config's YAML directly.
fn config_facts(config: &Path, scenario: &str) -> (usize, usize) {
    let y: serde_norway::Value = serde_norway::from_str(&std::fs::read_to_string(config).unwrap()).unwrap();
    let sc = y["scenarios"].as_sequence().unwrap().iter().find(|s| s["name"].as_str() == Some(scenario)).unwrap();
    let set = sc["robots"].as_str().unwrap();
    (
        y["robot_sets"][set]["radii_m"].as_sequence().unwrap().len(),
        y["allocation"]["regions"].as_u64().unwrap() as usize,
    )
}

/// Executables named like the nodes in a directory of their own, so that `--dry-run` resolves them
/// whether or not the real ones are built.
fn stub_bin_dir() -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("launch-stubs-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    for exe in ["task_allocator", "density_server", "coverage_controller", "swarm_viz", "swarm_sim"] {
        let p = d.join(exe);
        std::fs::write(&p, "#!/bin/sh\nexit 0\n").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    d
}

/// `swarm launch SPEC ARGS --dry-run`: the `[label] command` lines, each split into words.
fn dry_run(spec_file: &Path, args: &[String]) -> Vec<(String, Vec<String>)> {
    let stubs = stub_bin_dir();
    let path = format!("{}:{}", stubs.display(), std::env::var("PATH").unwrap_or_default());
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_swarm"))
        .arg("launch")
        .arg(spec_file)
        .args(args)
        .arg("--dry-run")
        .env("PATH", path)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let (so, se) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{} {args:?} --dry-run failed:\n{so}\n{se}", spec_file.display());
    so.lines()
        .map(|l| {
            let (label, cmd) = l.strip_prefix('[').and_then(|l| l.split_once("] ")).unwrap_or_else(|| panic!("{l}"));
            (label.to_string(), cmd.split_whitespace().map(String::from).collect())
        })
        .collect()
}

fn flag<'a>(words: &'a [String], f: &str) -> Option<&'a str> {
    words.iter().position(|w| w == f).map(|i| words[i + 1].as_str())
}

fn program_is(words: &[String], exe: &str) -> bool {
    Path::new(&words[0]).file_name().is_some_and(|f| f == exe)
}

/// Checks one dry run: ℓ density servers for regions 1..ℓ, n controllers for robots 1..n, the
/// allocator and the sim given the same scenario, ℓ and start, and no other node a config (they
/// learn the plan from the assignments).
fn check_layout(lines: &[(String, Vec<String>)], scenario: &str, l: usize, n: usize, mode: &str) {
    let of = |exe: &str| lines.iter().filter(|(_, w)| program_is(w, exe)).map(|(_, w)| w).collect::<Vec<_>>();
    let ds = of("density_server");
    assert_eq!(ds.len(), l, "density servers for ℓ = {l}: {lines:?}");
    for (j, w) in ds.iter().enumerate() {
        assert_eq!(flag(w, "--region"), Some((j + 1).to_string().as_str()));
        assert!(w.contains(&format!("__ns:=/region_{}", j + 1)), "{w:?}");
    }
    let cs = of("coverage_controller");
    assert_eq!(cs.len(), n, "controllers for n = {n}");
    for (i, w) in cs.iter().enumerate() {
        assert_eq!(flag(w, "--robot"), Some((i + 1).to_string().as_str()));
        assert!(w.contains(&format!("__ns:=/robot_{}", i + 1)), "{w:?}");
    }
    assert_eq!(of("task_allocator").len(), 1);
    let sim = of("swarm_sim");
    assert_eq!(sim.len(), 1);
    assert_eq!(flag(sim[0], "--mode"), Some(mode));
    assert_eq!(lines.last().map(|(label, _)| label.as_str()), Some("swarm_sim"), "swarm_sim starts last");
    for (label, w) in lines {
        if program_is(w, "task_allocator") || program_is(w, "swarm_sim") {
            assert_eq!(flag(w, "--scenario"), Some(scenario), "{label}");
            assert_eq!(flag(w, "--regions"), Some(l.to_string().as_str()), "{label}");
            assert_eq!(flag(w, "--start"), Some("0"), "{label}");
        } else {
            assert_eq!(flag(w, "--config"), None, "{label} needs no config");
        }
    }
}

#[test]
fn paper_and_demo_specs_start_one_density_server_per_region_and_one_controller_per_robot() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let paper_cfg = root.join("config/paper.yaml");
    for (file, mode) in [("paper.yaml", "lockstep"), ("demo.yaml", "realtime")] {
        for scenario in ["clustered-heterogeneous", "uniform-homogeneous"] {
            let (n, default_l) = config_facts(&paper_cfg, scenario);
            for l in 1..=6 {
                let lines = dry_run(&spec(file), &[format!("scenario:={scenario}"), format!("regions:={l}")]);
                check_layout(&lines, scenario, l, n, mode);
            }
            // Without regions:=, ℓ is the config's allocation.regions.
            let lines = dry_run(&spec(file), &[format!("scenario:={scenario}")]);
            check_layout(&lines, scenario, default_l, n, mode);
        }
    }
    // Another config: its own robot count and default ℓ.
    let small = root.join("tests/fixtures/valid/small.yaml");
    let (n, l) = config_facts(&small, "corners-trio");
    let lines =
        dry_run(&spec("paper.yaml"), &[format!("config:={}", small.display()), "scenario:=corners-trio".into()]);
    check_layout(&lines, "corners-trio", l, n, "lockstep");
    // viz:=true adds swarm_viz before swarm_sim.
    let lines = dry_run(&spec("paper.yaml"), &["viz:=true".into()]);
    assert_eq!(lines[lines.len() - 2].0, "swarm_viz");
}

/// Every spec in `launch_specs/`: one dead-man limit (swarm_sim's command timeout is the
/// controllers' staleness limit, whatever `stale_after_ms:=` says), the simulator and the allocator
/// end the launch when they exit, and the controllers, density servers and swarm_viz respawn as
/// `respawn:=` says (by default in real time, not in lockstep).
#[test]
fn every_shipped_spec_has_one_dead_man_limit_and_supervises_its_nodes() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_specs");
    let mut specs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    specs.sort();
    assert!(specs.len() >= 2, "{specs:?}");
    for file in &specs {
        let load = |cli: &[&str]| {
            let cli = parse_cli_args(&cli.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
            coverage_swarm::launch::load(file, &cli).unwrap_or_else(|e| panic!("{}: {e:#}", file.display()))
        };
        let exe = |n: &NodeProc| Path::new(&n.exec).file_name().unwrap().to_string_lossy().into_owned();
        let flag_of = |n: &NodeProc, f: &str| -> Option<String> {
            n.args.iter().position(|w| w == f).map(|i| n.args[i + 1].clone())
        };
        let default_respawn = load(&[]).args.iter().find(|(k, _)| k == "respawn").map(|(_, v)| v == "true");
        // The vehicle backend is swarm_sim or crazyflie_bridge (which always flies in real time).
        let backend = |n: &NodeProc| matches!(exe(n).as_str(), "swarm_sim" | "crazyflie_bridge");
        let realtime = load(&[])
            .nodes
            .iter()
            .any(|n| flag_of(n, "--mode").as_deref() == Some("realtime") || exe(n) == "crazyflie_bridge");
        assert_eq!(default_respawn, Some(realtime), "{}: respawn by default in real time only", file.display());
        for (cli, respawn) in [
            (vec!["viz:=true"], realtime),
            (vec!["viz:=true", "stale_after_ms:=750", "respawn:=true"], true),
            (vec!["viz:=true", "stale_after_ms:=40", "respawn:=false", "respawn_delay:=2.5"], false),
        ] {
            let p = load(&cli);
            let what = format!("{} {cli:?}", file.display());
            let sim: Vec<&NodeProc> = p.nodes.iter().filter(|n| backend(n)).collect();
            assert_eq!(sim.len(), 1, "{what}");
            let timeout = flag_of(sim[0], "--cmd-timeout-ms")
                .unwrap_or_else(|| panic!("{what}: {} has no --cmd-timeout-ms", sim[0].label));
            if let Some(given) = cli.iter().find_map(|a| a.strip_prefix("stale_after_ms:=")) {
                assert_eq!(timeout, given, "{what}");
            }
            let controllers: Vec<&NodeProc> = p.nodes.iter().filter(|n| exe(n) == "coverage_controller").collect();
            assert!(!controllers.is_empty(), "{what}");
            for c in &controllers {
                assert_eq!(flag_of(c, "--stale-after-ms").as_deref(), Some(timeout.as_str()), "{what}: {}", c.label);
            }
            let delay = cli.iter().find_map(|a| a.strip_prefix("respawn_delay:=")).unwrap_or("1.0");
            for n in &p.nodes {
                match exe(n).as_str() {
                    "swarm_sim" | "crazyflie_bridge" | "task_allocator" => {
                        assert_eq!(
                            n.policy,
                            Policy { on_exit: OnExit::Shutdown, ..Policy::default() },
                            "{what}: {}",
                            n.label
                        )
                    }
                    "coverage_controller" | "density_server" | "swarm_viz" => {
                        assert_eq!(n.policy.on_exit, OnExit::Continue, "{what}: {}", n.label);
                        assert_eq!(n.policy.respawn, respawn, "{what}: {}", n.label);
                        assert_eq!(n.policy.respawn_delay.as_secs_f64(), delay.parse::<f64>().unwrap(), "{what}");
                        assert_eq!(n.policy.respawn_max_retries, None, "{what}");
                    }
                    other => panic!("{what}: unexpected node {other}"),
                }
            }
        }
    }
}

#[test]
fn paper_spec_names_an_unknown_scenario_or_config() {
    let e = err(parse_str(
        &std::fs::read_to_string(spec("paper.yaml")).unwrap(),
        &spec("paper.yaml"),
        &parse_cli_args(&v(&["scenario:=nope"])).unwrap(),
        &env,
    ));
    assert!(e.contains("launch[11].let: value: `$(scenario_robots ...)`: config"), "{e}");
    assert!(e.contains("has no scenario 'nope' (it has: uniform-homogeneous, clustered-homogeneous"), "{e}");
    let e = err(parse_str(
        &std::fs::read_to_string(spec("paper.yaml")).unwrap(),
        &spec("paper.yaml"),
        &parse_cli_args(&v(&["config:=/nonexistent/c.yaml"])).unwrap(),
        &env,
    ));
    assert!(
        e.contains(
            "launch[2].arg 'regions': default: `$(allocation_regions ...)`: cannot read config /nonexistent/c.yaml"
        ),
        "{e}"
    );
    let e = err(parse_str(
        &std::fs::read_to_string(spec("paper.yaml")).unwrap(),
        &spec("paper.yaml"),
        &parse_cli_args(&v(&["config:=/dev/zero", "regions:=2"])).unwrap(),
        &env,
    ));
    assert!(e.contains("config /dev/zero is not a regular file"), "{e}");
}

// ---- resource bounds -----------------------------------------------------------------------------

/// `swarm launch FILE --dry-run` on `text` with its address space limited to `mem_mb`: (exit code,
/// stderr). The limit turns an allocation without bound into a failed run instead of a swapping
/// machine.
fn dry_run_limited(name: &str, text: &str, mem_mb: u64) -> (Option<i32>, String) {
    use std::os::unix::process::{CommandExt, ExitStatusExt};
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("launch-bounds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_swarm"));
    cmd.arg("launch").arg(&f).arg("--dry-run");
    let bytes = mem_mb << 20;
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            let lim = libc::rlimit { rlim_cur: bytes, rlim_max: bytes };
            if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let o = cmd.output().unwrap();
    let se = String::from_utf8_lossy(&o.stderr).into_owned();
    (o.status.code().or(o.status.signal().map(|s| 128 + s)), se)
}

/// 200 000 nested `$(var …)` in a node's `args` (a stack overflow without a depth limit).
fn nested_var_spec(depth: usize) -> String {
    format!("launch:\n  - node: {{ exec: sh, args: \"{}x{}\" }}\n", "$(var ".repeat(depth), ")".repeat(depth))
}

/// `let` v_k = v_{k-1} twice, from 64 bytes: v_40 would be 64 × 2^40 bytes.
fn let_bomb_spec(levels: usize) -> String {
    let mut s = format!("launch:\n  - let: {{ name: v0, value: \"{}\" }}\n", "x".repeat(64));
    for k in 1..=levels {
        s += &format!("  - let: {{ name: v{k}, value: \"$(var v{})$(var v{})\" }}\n", k - 1, k - 1);
    }
    s + &format!("  - node: {{ exec: sh, args: \"$(var v{levels})\" }}\n")
}

#[test]
fn deeply_nested_substitutions_are_rejected_not_a_stack_overflow() {
    let text = nested_var_spec(200_000);
    assert!(text.len() < MAX_SPEC_BYTES);
    let (code, se) = dry_run_limited("nested.yaml", &text, 512);
    assert_eq!(code, Some(2), "{se}");
    assert!(
        se.contains("nested.yaml: launch[0].node (exec 'sh'): args: substitutions nested more than 16 deep"),
        "{se}"
    );
    // At the limit it parses (and then names the undefined argument).
    let e = err(inline(&nested_var_spec(MAX_SUBST_DEPTH), &[]));
    assert!(e.contains("undefined launch argument 'x'"), "{e}");
}

#[test]
fn let_expansion_bomb_is_rejected_at_the_first_value_over_the_limit() {
    let (code, se) = dry_run_limited("bomb.yaml", &let_bomb_spec(40), 512);
    assert_eq!(code, Some(2), "{se}");
    // 64 × 2^10 = 65 536 bytes is the limit; v11 would be twice that.
    assert_eq!(MAX_VALUE_BYTES, 64 << 10);
    assert!(se.contains("bomb.yaml: launch[11].let: value: expands to 131072 bytes, above the limit of 65536"), "{se}");
    // One value referring to v10 a thousand times: the size is estimated, not built.
    let mut text = let_bomb_spec(10);
    text += &format!("  - let: {{ name: wide, value: \"{}\" }}\n", "$(var v10)".repeat(1000));
    let e = err(inline(&text, &[]));
    assert!(e.contains(&format!("launch[12].let: value: expands to {} bytes", 1000 * 65536)), "{e}");
}

#[test]
fn for_each_work_is_estimated_before_it_is_done() {
    // 1000 × 1000 nested iterations: refused before the first, the inner loop's range being literal.
    let e = err(inline(
        "launch:\n  - for_each: { var: i, range: '1..1000', children: [{ for_each: { var: j, range: '1..1000', children: [{ let: { name: a, value: b } }] } }] }\n",
        &[],
    ));
    assert!(e.contains("launch[0].for_each: 1000 values × 1001 entries = 1001000 entries to walk"), "{e}");
    assert!(e.contains(&format!("above the limit of {MAX_ENTRIES}")), "{e}");
    // With a substituted inner range, the running count stops it: 1 + 9 × 1001 entries walked, then
    // the tenth inner loop would need 1000 more.
    let e = err(inline(
        "launch:\n  - let: { name: n, value: '1000' }\n  - for_each: { var: i, range: '1..1000', children: [{ for_each: { var: j, range: '1..$(var n)', children: [{ let: { name: a, value: b } }] } }] }\n",
        &[],
    ));
    assert!(e.contains("launch[1].for_each(i=10)[0].for_each: 1000 values × 1 entries = 1000 entries to walk, above the limit of 10000 (9012 walked before)"), "{e}");
    // Too many nodes.
    let e = err(inline(
        "launch:\n  - for_each: { var: i, range: '1..600', children: [{ node: { exec: x } }] }\n  - for_each: { var: i, range: '1..401', children: [{ node: { exec: x } }] }\n",
        &[],
    ));
    assert!(e.contains(&format!("launch[1].for_each(i=401)[0].node (exec 'x'): more than {MAX_NODES} nodes")), "{e}");
    // A large body times many values: the substituted text is estimated first.
    let body = "a".repeat(60_000);
    let e = err(inline(
        &format!("launch:\n  - for_each: {{ var: i, range: '1..1000', children: [{{ node: {{ exec: x, args: '{body}' }} }}] }}\n"),
        &[],
    ));
    assert!(e.contains("launch[0].for_each: 1000 values × ~"), "{e}");
    assert!(e.contains(&format!("bytes of text to substitute, above the limit of {MAX_EXPANDED_BYTES}")), "{e}");
    // Values that grow inside the loop are caught by the running count.
    let mut text = let_bomb_spec(10);
    text += "  - for_each: { var: i, range: '1..1000', children: [{ node: { exec: x, args: '$(var v10)' } }] }\n";
    let e = err(inline(&text, &[]));
    assert!(e.contains("the spec expands to more than 16777216 bytes of substituted text"), "{e}");
}

#[test]
fn yaml_nesting_and_size_are_bounded() {
    let deep = format!(
        "launch:\n  - node: {{ exec: x, param: [{{ name: p, value: {}1{} }}] }}\n",
        "[".repeat(40),
        "]".repeat(40)
    );
    let e = err(inline(&deep, &[]));
    assert!(e.contains("inline.yaml:2:"), "{e}");
    assert!(e.contains(&format!("YAML nested more than {MAX_YAML_DEPTH} levels deep")), "{e}");
    let ok = format!(
        "launch:\n  - node: {{ exec: x, param: [{{ name: p, value: {}1{} }}] }}\n",
        "[".repeat(20),
        "]".repeat(20)
    );
    assert!(inline(&ok, &[]).unwrap_err().to_string().contains("nested lists/maps are not supported"));
    // 1 MB of nesting: refused by the pre-pass at the 33rd level (without it libyaml's scanner
    // works for many minutes). Top-level map = 1, `[` from column 9.
    let (code, se) = dry_run_limited("deep.yaml", &format!("launch: {}", "[".repeat(1 << 20)), 512);
    assert_eq!(code, Some(2), "{se}");
    assert!(se.contains("deep.yaml:1:41: YAML nested more than 32 levels deep"), "{se}");
    let big = vec![b' '; MAX_SPEC_BYTES + 1];
    let e = format!("{:#}", parse_bytes(&big, Path::new("big.yaml"), &[], &env).unwrap_err());
    assert!(
        e.contains(&format!("big.yaml: the spec is {} bytes, above the limit of {MAX_SPEC_BYTES}", MAX_SPEC_BYTES + 1)),
        "{e}"
    );
    let e = format!(
        "{:#}",
        parse_bytes(b"launch:\n  - node: { exec: \"a\xff\" }\n", Path::new("enc.yaml"), &[], &env).unwrap_err()
    );
    assert!(e.contains("enc.yaml:2:21: not valid UTF-8 (byte 28)"), "{e}");
}

// ---- fuzzing ---------------------------------------------------------------------------------------

mod fuzz {
    use super::*;
    use proptest::prelude::*;
    use serde_norway::{Mapping, Value};

    /// `PROPTEST_CASES` if set (a longer run), else a short run for the test suite.
    fn config() -> ProptestConfig {
        let cases = std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(64);
        ProptestConfig { cases, failure_persistence: None, ..ProptestConfig::default() }
    }

    /// What any input must give: a plan within the limits, or an error naming the file.
    fn check(r: anyhow::Result<LaunchPlan>) {
        match r {
            Ok(p) => {
                assert!(p.nodes.len() <= MAX_NODES);
                for n in &p.nodes {
                    assert!(n.args.iter().map(String::len).sum::<usize>() <= 3 * MAX_VALUE_BYTES + 1024);
                }
            }
            Err(e) => assert!(format!("{e:#}").contains("fuzz.yaml"), "{e:#}"),
        }
    }

    fn parse(bytes: &[u8], cli: &[(String, String)]) -> anyhow::Result<LaunchPlan> {
        parse_bytes(bytes, Path::new("fuzz.yaml"), cli, &env)
    }

    fn cli_a() -> Vec<(String, String)> {
        vec![("a".to_string(), "1".to_string())]
    }

    /// Pieces of text that mean something to the YAML parser, the entry walker or the substitutions.
    const TOKENS: &[&str] = &[
        "launch:",
        "\n",
        "  ",
        "- ",
        "{",
        "}",
        "[",
        "]",
        ",",
        ": ",
        "node:",
        "exec: x",
        "args: ",
        "arg:",
        "let:",
        "group:",
        "for_each:",
        "var: i",
        "range: ",
        "values: ",
        "children:",
        "name: a",
        "value: ",
        "default: ",
        "$(var a)",
        "$(var i)",
        "$(var ",
        "$(env HOME_FOR_TEST)",
        "$(dirname)",
        "$(",
        ")",
        "'",
        "\"",
        "\\",
        "1..3",
        "1..999999",
        "&x",
        "*x",
        "!!str",
        "if: ",
        "true",
        "0",
        "..",
        "param:",
        "ros_args: ",
        "namespace: /r",
    ];

    fn token_soup() -> impl Strategy<Value = String> {
        proptest::collection::vec(proptest::sample::select(TOKENS), 0..80).prop_map(|t| t.concat())
    }

    /// A string field: literal words and substitutions of a few names.
    fn field() -> impl Strategy<Value = String> {
        // Mostly valid pieces (the specs define `a` and `b`; `i` is defined inside loops only), so
        // that many specs get through to nodes and loops; a few broken ones.
        let piece = prop_oneof![
            6 => "[a-z]{1,3}",
            3 => Just("$(var a)".to_string()),
            2 => Just("$(var b)".to_string()),
            1 => Just("$(var i)".to_string()),
            1 => Just("$(var $(var b))".to_string()),
            1 => Just("$(env HOME_FOR_TEST d)".to_string()),
            1 => Just("'q $(var a)'".to_string()),
            2 => Just(" ".to_string()),
            1 => Just("$(".to_string()),
        ];
        proptest::collection::vec(piece, 0..6).prop_map(|p| p.concat())
    }

    fn map(pairs: Vec<(&str, Value)>) -> Value {
        Value::Mapping(pairs.into_iter().map(|(k, v)| (Value::String(k.into()), v)).collect::<Mapping>())
    }

    fn entry(kind: &str, body: Value) -> Value {
        map(vec![(kind, body)])
    }

    /// Random specs of the supported entries, nested up to a few levels, with loops of random size.
    fn spec() -> impl Strategy<Value = Value> {
        let name = proptest::sample::select(&["a", "b", "c", "i", "x y"][..]).prop_map(|s| Value::String(s.into()));
        let leaf = prop_oneof![
            (name.clone(), field())
                .prop_map(|(n, d)| entry("arg", map(vec![("name", n), ("default", Value::String(d))]))),
            (name.clone(), field())
                .prop_map(|(n, v)| entry("let", map(vec![("name", n), ("value", Value::String(v))]))),
            ("[a-z]{1,4}", field(), field()).prop_map(|(e, a, ns)| entry(
                "node",
                map(vec![("exec", Value::String(e)), ("args", Value::String(a)), ("namespace", Value::String(ns))])
            )),
            field().prop_map(|n| entry("push-ros-namespace", map(vec![("namespace", Value::String(n))]))),
        ];
        leaf.prop_recursive(4, 64, 6, move |inner| {
            let children = proptest::collection::vec(inner, 0..6).prop_map(Value::Sequence);
            prop_oneof![
                children.clone().prop_map(|c| entry("group", c)),
                (0i64..3, 0i64..1100, children.clone(), proptest::bool::ANY).prop_map(|(a, b, c, use_var)| {
                    let range = if use_var { format!("{a}..$(var a)") } else { format!("{a}..{b}") };
                    entry(
                        "for_each",
                        map(vec![("var", Value::String("i".into())), ("range", Value::String(range)), ("children", c)]),
                    )
                }),
                (field(), children).prop_map(|(vals, c)| entry(
                    "for_each",
                    map(vec![("var", Value::String("i".into())), ("values", Value::String(vals)), ("children", c)])
                )),
            ]
        })
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
            check(parse(&bytes, &cli_a()));
        }

        #[test]
        fn token_soup_never_panics(text in token_soup()) {
            check(parse(text.as_bytes(), &cli_a()));
        }

        #[test]
        fn structured_specs_never_panic(entries in proptest::collection::vec(spec(), 0..8)) {
            // `b` names `a`, so `$(var $(var b))` is `$(var a)`.
            let mut all = vec![
                entry("arg", map(vec![("name", Value::String("a".into())), ("default", Value::String("3".into()))])),
                entry("let", map(vec![("name", Value::String("b".into())), ("value", Value::String("a".into()))])),
            ];
            all.extend(entries);
            let doc = map(vec![("launch", Value::Sequence(all))]);
            let text = serde_norway::to_string(&doc).unwrap();
            check(parse(text.as_bytes(), &[]));
            check(parse(text.as_bytes(), &cli_a()));
        }
    }
}
