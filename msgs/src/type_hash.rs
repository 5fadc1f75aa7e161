//! REP-2011 type hashes (`RIHS01_…`) of the messages the nodes publish and subscribe, computed
//! from their `.msg` definitions as rosidl's `rosidl_generator_type_description` does: each type
//! and every type it references become a `type_description_interfaces/TypeDescription` (type
//! names, field names and field types; default values and constants left out), serialised as
//! JSON (`", "` and `": "` separators, fields in definition order, referenced types sorted by
//! name), and hashed with SHA-256. Jazzy nodes advertise the hash in their endpoints' USER_DATA
//! (`typehash=RIHS01_…;`) and `ros2 topic info -v` shows it.
//!
//! The definitions: this package's own `msg/*.msg` and, under `ros/`, the Jazzy release's
//! definitions of the standard types used (copied unchanged).

use std::collections::{BTreeMap, BTreeSet};

/// `(type name, .msg text)` of every type known here.
pub const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Duration", include_str!("../ros/builtin_interfaces/msg/Duration.msg")),
    ("builtin_interfaces/msg/Time", include_str!("../ros/builtin_interfaces/msg/Time.msg")),
    ("coverage_swarm_msgs/msg/ControllerStatus", include_str!("../msg/ControllerStatus.msg")),
    ("coverage_swarm_msgs/msg/DensityPatch", include_str!("../msg/DensityPatch.msg")),
    ("coverage_swarm_msgs/msg/RegionAssignment", include_str!("../msg/RegionAssignment.msg")),
    ("coverage_swarm_msgs/msg/RegionStatus", include_str!("../msg/RegionStatus.msg")),
    ("crazyflie_interfaces/msg/FullState", include_str!("../ros/crazyflie_interfaces/msg/FullState.msg")),
    ("crazyflie_interfaces/msg/Status", include_str!("../ros/crazyflie_interfaces/msg/Status.msg")),
    ("diagnostic_msgs/msg/DiagnosticArray", include_str!("../ros/diagnostic_msgs/msg/DiagnosticArray.msg")),
    ("diagnostic_msgs/msg/DiagnosticStatus", include_str!("../ros/diagnostic_msgs/msg/DiagnosticStatus.msg")),
    ("diagnostic_msgs/msg/KeyValue", include_str!("../ros/diagnostic_msgs/msg/KeyValue.msg")),
    ("geometry_msgs/msg/Point", include_str!("../ros/geometry_msgs/msg/Point.msg")),
    ("geometry_msgs/msg/Pose", include_str!("../ros/geometry_msgs/msg/Pose.msg")),
    ("geometry_msgs/msg/PoseArray", include_str!("../ros/geometry_msgs/msg/PoseArray.msg")),
    ("geometry_msgs/msg/PoseStamped", include_str!("../ros/geometry_msgs/msg/PoseStamped.msg")),
    ("geometry_msgs/msg/Quaternion", include_str!("../ros/geometry_msgs/msg/Quaternion.msg")),
    ("geometry_msgs/msg/Transform", include_str!("../ros/geometry_msgs/msg/Transform.msg")),
    ("geometry_msgs/msg/TransformStamped", include_str!("../ros/geometry_msgs/msg/TransformStamped.msg")),
    ("geometry_msgs/msg/Twist", include_str!("../ros/geometry_msgs/msg/Twist.msg")),
    ("geometry_msgs/msg/TwistStamped", include_str!("../ros/geometry_msgs/msg/TwistStamped.msg")),
    ("geometry_msgs/msg/Vector3", include_str!("../ros/geometry_msgs/msg/Vector3.msg")),
    ("nav_msgs/msg/MapMetaData", include_str!("../ros/nav_msgs/msg/MapMetaData.msg")),
    ("nav_msgs/msg/OccupancyGrid", include_str!("../ros/nav_msgs/msg/OccupancyGrid.msg")),
    ("rcl_interfaces/msg/FloatingPointRange", include_str!("../ros/rcl_interfaces/msg/FloatingPointRange.msg")),
    ("rcl_interfaces/msg/IntegerRange", include_str!("../ros/rcl_interfaces/msg/IntegerRange.msg")),
    ("rcl_interfaces/msg/ListParametersResult", include_str!("../ros/rcl_interfaces/msg/ListParametersResult.msg")),
    ("rcl_interfaces/msg/ParameterDescriptor", include_str!("../ros/rcl_interfaces/msg/ParameterDescriptor.msg")),
    ("rcl_interfaces/msg/SetParametersResult", include_str!("../ros/rcl_interfaces/msg/SetParametersResult.msg")),
    ("rcl_interfaces/msg/Log", include_str!("../ros/rcl_interfaces/msg/Log.msg")),
    ("rcl_interfaces/msg/Parameter", include_str!("../ros/rcl_interfaces/msg/Parameter.msg")),
    ("rcl_interfaces/msg/ParameterEvent", include_str!("../ros/rcl_interfaces/msg/ParameterEvent.msg")),
    ("rcl_interfaces/msg/ParameterValue", include_str!("../ros/rcl_interfaces/msg/ParameterValue.msg")),
    ("rmw_dds_common/msg/Gid", include_str!("../ros/rmw_dds_common/msg/Gid.msg")),
    ("rmw_dds_common/msg/NodeEntitiesInfo", include_str!("../ros/rmw_dds_common/msg/NodeEntitiesInfo.msg")),
    (
        "rmw_dds_common/msg/ParticipantEntitiesInfo",
        include_str!("../ros/rmw_dds_common/msg/ParticipantEntitiesInfo.msg"),
    ),
    ("rosgraph_msgs/msg/Clock", include_str!("../ros/rosgraph_msgs/msg/Clock.msg")),
    ("sensor_msgs/msg/BatteryState", include_str!("../ros/sensor_msgs/msg/BatteryState.msg")),
    ("sensor_msgs/msg/CompressedImage", include_str!("../ros/sensor_msgs/msg/CompressedImage.msg")),
    ("std_msgs/msg/ColorRGBA", include_str!("../ros/std_msgs/msg/ColorRGBA.msg")),
    ("std_msgs/msg/Header", include_str!("../ros/std_msgs/msg/Header.msg")),
    ("tf2_msgs/msg/TFMessage", include_str!("../ros/tf2_msgs/msg/TFMessage.msg")),
    ("visualization_msgs/msg/Marker", include_str!("../ros/visualization_msgs/msg/Marker.msg")),
    ("visualization_msgs/msg/MarkerArray", include_str!("../ros/visualization_msgs/msg/MarkerArray.msg")),
    ("visualization_msgs/msg/MeshFile", include_str!("../ros/visualization_msgs/msg/MeshFile.msg")),
    ("visualization_msgs/msg/UVCoordinate", include_str!("../ros/visualization_msgs/msg/UVCoordinate.msg")),
];

/// `(service type name, .srv text)`: each gives `<name>_Request` and `<name>_Response` (the
/// request and reply topics of a Jazzy service advertise those two hashes).
pub const SERVICES: &[(&str, &str)] = &[
    ("crazyflie_interfaces/srv/Land", include_str!("../ros/crazyflie_interfaces/srv/Land.srv")),
    (
        "crazyflie_interfaces/srv/NotifySetpointsStop",
        include_str!("../ros/crazyflie_interfaces/srv/NotifySetpointsStop.srv"),
    ),
    ("crazyflie_interfaces/srv/Takeoff", include_str!("../ros/crazyflie_interfaces/srv/Takeoff.srv")),
    ("rcl_interfaces/srv/DescribeParameters", include_str!("../ros/rcl_interfaces/srv/DescribeParameters.srv")),
    ("rcl_interfaces/srv/GetParameterTypes", include_str!("../ros/rcl_interfaces/srv/GetParameterTypes.srv")),
    ("rcl_interfaces/srv/GetParameters", include_str!("../ros/rcl_interfaces/srv/GetParameters.srv")),
    ("rcl_interfaces/srv/ListParameters", include_str!("../ros/rcl_interfaces/srv/ListParameters.srv")),
    ("rcl_interfaces/srv/SetParameters", include_str!("../ros/rcl_interfaces/srv/SetParameters.srv")),
    (
        "rcl_interfaces/srv/SetParametersAtomically",
        include_str!("../ros/rcl_interfaces/srv/SetParametersAtomically.srv"),
    ),
    ("std_srvs/srv/Empty", include_str!("../ros/std_srvs/srv/Empty.srv")),
    ("std_srvs/srv/SetBool", include_str!("../ros/std_srvs/srv/SetBool.srv")),
    ("std_srvs/srv/Trigger", include_str!("../ros/std_srvs/srv/Trigger.srv")),
];

/// One field of a `type_description_interfaces/IndividualTypeDescription`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    /// `type_description_interfaces/FieldType` id.
    pub type_id: u8,
    /// Array size or sequence bound (0: none).
    pub capacity: u64,
    /// Bound of a bounded string (0: none).
    pub string_capacity: u64,
    /// `pkg/msg/Type` of a nested type, else empty.
    pub nested_type_name: String,
}

/// A type's own fields (`IndividualTypeDescription`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Individual {
    pub type_name: String,
    pub fields: Vec<Field>,
}

/// Why a definition could not be read or a hash computed.
#[derive(Debug, PartialEq, Eq)]
pub struct TypeHashError(pub String);

impl std::fmt::Display for TypeHashError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for TypeHashError {}

/// `FieldType` ids of the scalar types; an array adds 48, a bounded sequence 96, an unbounded
/// one 144. `.msg`'s `char` is `uint8` and `byte` is `octet` in IDL.
fn scalar_id(t: &str) -> Option<u8> {
    Some(match t {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// Parses a `.msg` definition of `type_name` (`pkg/msg/Type`) into its fields.
pub fn parse_msg(type_name: &str, text: &str) -> Result<Individual, TypeHashError> {
    let pkg = type_name.split('/').next().unwrap_or_default();
    let err = |line: usize, what: String| TypeHashError(format!("{type_name}.msg line {line}: {what}"));
    let mut fields = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or_default().trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.splitn(2, char::is_whitespace);
        let (ty, rest) = (parts.next().unwrap_or_default(), parts.next().unwrap_or_default().trim());
        // A constant: `TYPE NAME=VALUE`; not part of the description.
        if rest.contains('=') {
            continue;
        }
        let name = rest.split_whitespace().next().ok_or_else(|| err(k + 1, format!("'{line}': no field name")))?;
        let (base, offset, capacity) = match ty.find('[') {
            None => (ty, 0u8, 0u64),
            Some(i) => {
                let inner = ty[i + 1..].strip_suffix(']').ok_or_else(|| err(k + 1, format!("'{ty}': unclosed '['")))?;
                let number = |s: &str| s.parse::<u64>().map_err(|_| err(k + 1, format!("'{ty}': bad size '{s}'")));
                if inner.is_empty() {
                    (&ty[..i], 144, 0)
                } else if let Some(b) = inner.strip_prefix("<=") {
                    (&ty[..i], 96, number(b)?)
                } else {
                    (&ty[..i], 48, number(inner)?)
                }
            }
        };
        let (id, string_capacity, nested) = if let Some((s, bound)) = base.split_once("<=") {
            let n = bound.parse::<u64>().map_err(|_| err(k + 1, format!("'{base}': bad string bound")))?;
            match s {
                "string" => (21, n, String::new()),
                "wstring" => (22, n, String::new()),
                _ => return Err(err(k + 1, format!("'{base}': only strings have a bound"))),
            }
        } else if let Some(id) = scalar_id(base) {
            (id, 0, String::new())
        } else {
            let nested = match base.split_once('/') {
                Some((p, t)) => format!("{p}/msg/{t}"),
                None => format!("{pkg}/msg/{base}"),
            };
            (1, 0, nested)
        };
        fields.push(Field {
            name: name.to_owned(),
            type_id: id + offset,
            capacity,
            string_capacity,
            nested_type_name: nested,
        });
    }
    // rosidl gives a struct without fields the one member `uint8 structure_needs_at_least_one_member`
    // (an IDL struct needs a member); it is part of the description, and of the wire format.
    if fields.is_empty() {
        fields.push(Field {
            name: "structure_needs_at_least_one_member".to_owned(),
            type_id: 3,
            capacity: 0,
            string_capacity: 0,
            nested_type_name: String::new(),
        });
    }
    Ok(Individual { type_name: type_name.to_owned(), fields })
}

/// The request and response parts of a `.srv` text, split at its `---` line (which may be the
/// first line: std_srvs/Empty's request has no fields).
fn split_srv(text: &str) -> Option<(String, String)> {
    let lines: Vec<&str> = text.lines().collect();
    let at = lines.iter().position(|l| l.trim() == "---")?;
    Some((lines[..at].join("\n"), lines[at + 1..].join("\n")))
}

/// Every type of [`DEFINITIONS`] and the request and response types of [`SERVICES`], parsed.
pub fn definitions() -> Result<BTreeMap<String, Individual>, TypeHashError> {
    let mut out: BTreeMap<String, Individual> =
        DEFINITIONS.iter().map(|(n, t)| parse_msg(n, t).map(|d| (n.to_string(), d))).collect::<Result<_, _>>()?;
    for (name, text) in SERVICES {
        let (req, rep) = split_srv(text).ok_or_else(|| TypeHashError(format!("{name}.srv: no '---' line")))?;
        for (suffix, part) in [("_Request", req), ("_Response", rep)] {
            let n = format!("{name}{suffix}");
            out.insert(n.clone(), parse_msg(&n, &part)?);
        }
    }
    Ok(out)
}

fn json_str(s: &str, out: &mut String) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || (c as u32) > 0x7e => {
                let mut buf = [0u16; 2];
                for u in c.encode_utf16(&mut buf) {
                    out.push_str(&format!("\\u{u:04x}"));
                }
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

fn json_individual(d: &Individual, out: &mut String) {
    out.push_str("{\"type_name\": ");
    json_str(&d.type_name, out);
    out.push_str(", \"fields\": [");
    for (i, f) in d.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str("{\"name\": ");
        json_str(&f.name, out);
        out.push_str(&format!(
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": ",
            f.type_id, f.capacity, f.string_capacity
        ));
        json_str(&f.nested_type_name, out);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// The hashed representation of `type_name` with every type it references (from `defs`).
pub fn hashable_json(type_name: &str, defs: &BTreeMap<String, Individual>) -> Result<String, TypeHashError> {
    let top = defs.get(type_name).ok_or_else(|| TypeHashError(format!("no definition of {type_name}")))?;
    let mut referenced = BTreeSet::new();
    let mut queue: Vec<&str> =
        top.fields.iter().map(|f| f.nested_type_name.as_str()).filter(|n| !n.is_empty()).collect();
    while let Some(n) = queue.pop() {
        if referenced.insert(n) {
            let d = defs
                .get(n)
                .ok_or_else(|| TypeHashError(format!("{type_name} references {n}, which has no definition")))?;
            queue.extend(d.fields.iter().map(|f| f.nested_type_name.as_str()).filter(|n| !n.is_empty()));
        }
    }
    let mut out = String::from("{\"type_description\": ");
    json_individual(top, &mut out);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, n) in referenced.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        json_individual(&defs[*n], &mut out);
    }
    out.push_str("]}");
    Ok(out)
}

/// `RIHS01_<64 hex digits>` of `type_name` (`pkg/msg/Type`).
pub fn type_hash_in(type_name: &str, defs: &BTreeMap<String, Individual>) -> Result<String, TypeHashError> {
    let digest = sha256(hashable_json(type_name, defs)?.as_bytes());
    Ok(format!("RIHS01_{}", digest.iter().map(|b| format!("{b:02x}")).collect::<String>()))
}

/// `RIHS01_…` of `type_name` from [`DEFINITIONS`].
pub fn type_hash(type_name: &str) -> Result<String, TypeHashError> {
    type_hash_in(type_name, &definitions()?)
}

/// The hashes of every type of [`definitions`], by type name (`pkg/msg/Type`,
/// `pkg/srv/Type_Request`, `pkg/srv/Type_Response`).
pub fn all_type_hashes() -> Result<BTreeMap<String, String>, TypeHashError> {
    let defs = definitions()?;
    defs.keys().map(|n| type_hash_in(n, &defs).map(|h| (n.clone(), h))).collect()
}

/// SHA-256 (FIPS 180-4).
pub fn sha256(data: &[u8]) -> [u8; 32] {
    const K: [u32; 64] = [
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5, 0xd807aa98,
        0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786,
        0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8,
        0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13,
        0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819,
        0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a,
        0x5b9cca4f, 0x682e6ff3, 0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2,
    ];
    let mut h: [u32; 8] =
        [0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19];
    let mut msg = data.to_vec();
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&((data.len() as u64) * 8).to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 64];
        for (i, c) in block.chunks_exact(4).enumerate() {
            w[i] = u32::from_be_bytes([c[0], c[1], c[2], c[3]]);
        }
        for i in 16..64 {
            let s0 = w[i - 15].rotate_right(7) ^ w[i - 15].rotate_right(18) ^ (w[i - 15] >> 3);
            let s1 = w[i - 2].rotate_right(17) ^ w[i - 2].rotate_right(19) ^ (w[i - 2] >> 10);
            w[i] = w[i - 16].wrapping_add(s0).wrapping_add(w[i - 7]).wrapping_add(s1);
        }
        let [mut a, mut b, mut c, mut d, mut e, mut f, mut g, mut hh] = h;
        for i in 0..64 {
            let s1 = e.rotate_right(6) ^ e.rotate_right(11) ^ e.rotate_right(25);
            let ch = (e & f) ^ (!e & g);
            let t1 = hh.wrapping_add(s1).wrapping_add(ch).wrapping_add(K[i]).wrapping_add(w[i]);
            let s0 = a.rotate_right(2) ^ a.rotate_right(13) ^ a.rotate_right(22);
            let maj = (a & b) ^ (a & c) ^ (b & c);
            let t2 = s0.wrapping_add(maj);
            hh = g;
            g = f;
            f = e;
            e = d.wrapping_add(t1);
            d = c;
            c = b;
            b = a;
            a = t1.wrapping_add(t2);
        }
        for (x, y) in h.iter_mut().zip([a, b, c, d, e, f, g, hh]) {
            *x = x.wrapping_add(y);
        }
    }
    let mut out = [0u8; 32];
    for (i, x) in h.iter().enumerate() {
        out[4 * i..4 * i + 4].copy_from_slice(&x.to_be_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    #[test]
    fn sha256_matches_the_fips_180_examples() {
        assert_eq!(hex(&sha256(b"abc")), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        assert_eq!(hex(&sha256(b"")), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
        assert_eq!(
            hex(&sha256(b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq")),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"
        );
    }

    #[test]
    fn msg_field_types_map_to_their_type_description_ids() {
        let d = parse_msg(
            "p/msg/T",
            "# comment\nuint8 A=1\nchar[16] gid\nstring<=8 s\nfloat64[<=3] v  # x\nOther[] o\nq/Thing t 0\nbyte b\n",
        )
        .unwrap();
        let f: Vec<_> = d
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.type_id, f.capacity, f.string_capacity, f.nested_type_name.as_str()))
            .collect();
        assert_eq!(
            f,
            vec![
                ("gid", 51, 16, 0, ""),
                ("s", 21, 0, 8, ""),
                ("v", 107, 3, 0, ""),
                ("o", 145, 0, 0, "p/msg/Other"),
                ("t", 1, 0, 0, "q/msg/Thing"),
                ("b", 16, 0, 0, ""),
            ]
        );
        assert!(parse_msg("p/msg/T", "int32[x] a").unwrap_err().0.contains("line 1"));
    }

    #[test]
    fn an_empty_part_gets_rosidls_placeholder_member() {
        let (req, rep) = split_srv("---\nbool ok\n").unwrap();
        let req = parse_msg("p/srv/S_Request", &req).unwrap();
        assert_eq!(req.fields.len(), 1);
        assert_eq!((req.fields[0].name.as_str(), req.fields[0].type_id), ("structure_needs_at_least_one_member", 3));
        assert_eq!(parse_msg("p/srv/S_Response", &rep).unwrap().fields[0].name, "ok");
        let (_, rep) = split_srv("uint8 a\n---\n").unwrap();
        assert_eq!(parse_msg("p/srv/S_Response", &rep).unwrap().fields[0].name, "structure_needs_at_least_one_member");
        assert!(split_srv("uint8 a\n").is_none());
    }

    #[test]
    fn the_hashed_json_has_rosidls_layout() {
        let defs = definitions().unwrap();
        assert_eq!(
            hashable_json("builtin_interfaces/msg/Time", &defs).unwrap(),
            "{\"type_description\": {\"type_name\": \"builtin_interfaces/msg/Time\", \"fields\": [\
             {\"name\": \"sec\", \"type\": {\"type_id\": 6, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}, \
             {\"name\": \"nanosec\", \"type\": {\"type_id\": 7, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}]}, \
             \"referenced_type_descriptions\": []}"
        );
        // Referenced types sorted by name, each once.
        let j = hashable_json("geometry_msgs/msg/TwistStamped", &defs).unwrap();
        let order: Vec<usize> = [
            "builtin_interfaces/msg/Time\"",
            "geometry_msgs/msg/Twist\"",
            "geometry_msgs/msg/Vector3\"",
            "std_msgs/msg/Header\"",
        ]
        .iter()
        .map(|n| j.rfind(&format!("\"type_name\": \"{n}")).unwrap())
        .collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{j}");
    }

    #[test]
    fn every_definition_hashes() {
        let h = all_type_hashes().unwrap();
        assert_eq!(h.len(), DEFINITIONS.len() + 2 * SERVICES.len());
        assert!(h.values().all(|v| v.len() == 7 + 64 && v.starts_with("RIHS01_")));
    }
}
