//! The interface package's `.msg` files and the Rust structs agree field for field (names and order;
//! the types are pinned by the hand-written bytes in `golden_own.rs`).

use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::RosMessage;
use serde::Serialize;
use std::path::PathBuf;

/// (type, name) of each field of `msg/<NAME>.msg`, comments and blank lines skipped.
fn msg_fields(name: &str) -> Vec<(String, String)> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("msg").join(format!("{name}.msg"));
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| !l.is_empty())
        .map(|l| {
            let mut it = l.split_whitespace();
            let (ty, field) = (it.next().unwrap(), it.next().expect("field name"));
            assert!(it.next().is_none(), "constants/defaults not expected: {l}");
            (ty.to_owned(), field.to_owned())
        })
        .collect()
}

/// Top-level field names of a struct in declaration order (serde_json writes them in order).
fn rust_fields<T: Serialize + Default>() -> Vec<String> {
    let json = serde_json::to_string(&T::default()).unwrap();
    let (mut depth, mut in_str, mut escaped, mut cur, mut names) = (0, false, false, String::new(), Vec::new());
    let mut chars = json.chars().peekable();
    while let Some(c) = chars.next() {
        if in_str {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_str = false;
                if depth == 1 && chars.peek() == Some(&':') {
                    names.push(std::mem::take(&mut cur));
                }
                cur.clear();
            } else {
                cur.push(c);
            }
            continue;
        }
        match c {
            '"' => in_str = true,
            '{' | '[' => depth += 1,
            '}' | ']' => depth -= 1,
            _ => {}
        }
    }
    names
}

fn check<T: Serialize + Default + RosMessage>(expected_types: &[&str]) {
    let fields = msg_fields(T::NAME);
    let names: Vec<String> = fields.iter().map(|(_, n)| n.clone()).collect();
    assert_eq!(rust_fields::<T>(), names, "{}", T::NAME);
    let types: Vec<&str> = fields.iter().map(|(t, _)| t.as_str()).collect();
    assert_eq!(types, expected_types, "{}", T::NAME);
    assert_eq!(T::PACKAGE, "coverage_swarm_msgs");
}

#[test]
fn region_assignment() {
    check::<RegionAssignment>(&[
        "std_msgs/Header",
        "uint32",
        "uint32",
        "geometry_msgs/Point[]",
        "geometry_msgs/Point",
        "float64",
        "uint32[]",
        "float64[]",
        "geometry_msgs/Point[]",
        "geometry_msgs/Point[]",
        "float64",
        "float64",
        "float64",
        "string",
        "uint32",
        "uint32",
        "uint32",
        "uint32",
        "uint32[]",
        "geometry_msgs/Point",
        "geometry_msgs/Point",
        "float64",
        "uint32",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "uint64",
        "uint64",
        "uint64",
        "uint64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
        "float64",
    ]);
}

#[test]
fn density_patch() {
    check::<DensityPatch>(&[
        "std_msgs/Header",
        "uint64",
        "uint32",
        "uint32",
        "float64",
        "float64",
        "float64",
        "uint32",
        "uint32",
        "int32",
        "int32",
        "uint32",
        "uint32",
        "float64[]",
        "geometry_msgs/Point[]",
    ]);
}

#[test]
fn region_status() {
    check::<RegionStatus>(&["std_msgs/Header", "uint64", "uint32", "float64", "float64", "float64"]);
}

#[test]
fn controller_status() {
    check::<ControllerStatus>(&[
        "std_msgs/Header",
        "uint32",
        "uint64",
        "bool",
        "float64",
        "uint64",
        "uint64",
        "uint64",
        "float64",
        "uint64",
        "uint64",
        "uint64",
        "uint64",
        "uint32",
    ]);
}

#[test]
fn cmake_lists_every_msg_file() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let cmake = std::fs::read_to_string(dir.join("CMakeLists.txt")).unwrap();
    let mut n = 0;
    for e in std::fs::read_dir(dir.join("msg")).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(cmake.contains(&format!("\"msg/{name}\"")), "{name} missing from CMakeLists.txt");
        n += 1;
    }
    assert_eq!(n, 4);
    let package = std::fs::read_to_string(dir.join("package.xml")).unwrap();
    assert!(package.contains("<name>coverage_swarm_msgs</name>"));
    assert!(package.contains("<member_of_group>rosidl_interface_packages</member_of_group>"));
}
