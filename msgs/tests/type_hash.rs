//! The REP-2011 type hashes this crate computes equal ROS's own (`golden/type_hashes.txt`, written by
//! `tests/interop/type_hashes.py` from the Jazzy message packages' descriptions and, for the
//! project's `msg/*.msg`, by rosidl_generator_type_description).

use coverage_msgs::type_hash::{all_type_hashes, DEFINITIONS, SERVICES};
use std::collections::BTreeMap;

#[test]
fn every_type_hash_equals_the_one_ros_computes() {
    let golden: BTreeMap<String, String> = include_str!("golden/type_hashes.txt")
        .lines()
        .filter_map(|l| l.split_once(' '))
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect();
    assert_eq!(golden.len(), DEFINITIONS.len() + 2 * SERVICES.len(), "a golden hash for every type, none else");
    let ours = all_type_hashes().unwrap();
    for (name, want) in &golden {
        assert_eq!(ours.get(name), Some(want), "{name}");
    }
}
