//! `swarm launch` spec parsing: argv per node, substitutions, namespaces and the validation errors.

use coverage_swarm::launch::{parse_cli_args, parse_str, resolve_programs, LaunchPlan, NodeProc};
use std::path::{Path, PathBuf};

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
    assert!(sim.exit_on_done);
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
    assert!(!c1.exit_on_done);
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
    assert!(e.contains("unknown field `respawn`"), "{e}");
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
