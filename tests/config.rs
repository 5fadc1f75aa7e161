//! Config fixtures: every valid file loads; every invalid one is rejected before anything runs,
//! with an error naming the offending field (tests/fixtures/invalid/expected.json).

use coverage_core::config::{Config, LoadError};
use std::collections::BTreeMap;
use std::path::Path;

fn fixtures(kind: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(kind)
}

#[test]
fn valid_configs_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for p in [root.join("config/paper.yaml"), fixtures("valid").join("small.yaml")] {
        let c = Config::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(!c.scenarios.is_empty());
        for s in &c.scenarios {
            let r = c.resolve(s).unwrap();
            assert!(!r.targets.is_empty());
        }
    }
    let paper = Config::load(&root.join("config/paper.yaml")).unwrap();
    assert_eq!(paper.field().grid_dims(), (20, 20));
    assert_eq!(paper.start_count(), 50);
    assert_eq!(paper.simulation.steps(), 6000);
    assert_eq!(paper.simulation.record_every(), 5);
    for s in &paper.scenarios {
        let r = paper.resolve(s).unwrap();
        assert_eq!(r.targets.len(), 80, "{}", s.name);
        assert_eq!(r.radii.len(), 6);
    }
}

#[test]
fn every_invalid_config_is_rejected_naming_its_field() {
    let dir = fixtures("invalid");
    let expected: BTreeMap<String, String> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_none_or(|e| e != "yaml") {
            continue;
        }
        let stem = p.file_stem().unwrap().to_string_lossy().to_string();
        let want = expected.get(&stem).unwrap_or_else(|| panic!("{stem}.yaml has no entry in expected.json"));
        let err = match Config::load(&p) {
            Ok(_) => panic!("{stem}.yaml was accepted"),
            Err(e) => e,
        };
        let msg = err.to_string();
        assert!(msg.contains(want.as_str()), "{stem}.yaml: error '{msg}' does not name '{want}'");
        assert!(msg.contains(&p.display().to_string()), "{stem}.yaml: error '{msg}' does not name the file");
        if let LoadError::Invalid { source, .. } = &err {
            assert!(!source.reason.is_empty());
        }
        seen += 1;
    }
    assert_eq!(seen, expected.len(), "every expected.json entry has a fixture");
}

#[test]
fn missing_file_is_a_clear_error() {
    let e = Config::load(Path::new("/nonexistent/x.yaml")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/x.yaml") && e.contains("cannot read"), "{e}");
}
