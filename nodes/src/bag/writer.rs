//! A rosbag2 bag directory with one MCAP file, as Jazzy's `ros2 bag record -s mcap -o DIR`
//! writes it: `DIR/metadata.yaml` (BagMetadata version 9) and `DIR/<name of DIR>_0.mcap`.
//!
//! The MCAP file (the maintained `mcap` crate; no hand-written container): profile `ros2`; one
//! `ros2msg` schema per type (the `.msg` text with its dependencies, [`super::schema`]); one
//! `cdr` channel per topic with the metadata `offered_qos_profiles` (version-9 YAML) and
//! `topic_type_hash` (RIHS01); each message the CDR payload with its encapsulation header
//! `00 01 00 00`, log and publish time the same nanoseconds; uncompressed chunks of about
//! [`CHUNK_BYTES`] with message indexes (rosbag2's default storage preset has no compression
//! either); at the end the summary (schemas, channels, statistics, chunk and metadata indexes)
//! and the `rosbag2` metadata record holding the same BagMetadata as `metadata.yaml`.
//!
//! Crash safety: every finished chunk is flushed to the file at once, so a process killed
//! mid-run leaves a file whose complete chunks every MCAP reader can read (the summary and
//! `metadata.yaml` are written at the end only).

use super::schema::{offered_qos_profiles, qos_list_yaml, ros2msg_definition, topic_type_hash, SchemaError};
use ros2_client::QosProfile;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Target uncompressed chunk size: about a simulated second of a paper run (3 regions, 6 robots,
/// density grids at 2 Hz); a crash loses at most the chunk being filled.
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// The ROS distribution written into the metadata.
pub const ROS_DISTRO: &str = "jazzy";

/// The encapsulation header of little-endian plain CDR, which a bag stores before the payload.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why a bag could not be written.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("bag directory {0}: already exists (ros2 bag record refuses it too); choose another or remove it")]
    Exists(PathBuf),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: MCAP: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error("bag topic {topic}: {source}")]
    Schema { topic: String, source: SchemaError },
    #[error("bag topic index {0} does not exist")]
    NoTopic(usize),
    #[error("bag directory {0}: its name is not valid UTF-8 text")]
    Name(PathBuf),
}

/// One topic of a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicInfo {
    pub name: String,
    /// `pkg/msg/Type`.
    pub type_name: &'static str,
    /// Its writers' QoS.
    pub qos: QosProfile,
}

/// Counts of a finished (or interrupted) bag.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BagSummary {
    pub dir: PathBuf,
    pub file: PathBuf,
    /// Messages per topic, in the order the topics were given.
    pub counts: Vec<u64>,
    pub messages: u64,
    /// First and last log time, ns (0, 0 without messages).
    pub start_ns: u64,
    pub end_ns: u64,
    pub bytes: u64,
}

/// A bag being written.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    path: PathBuf,
    out: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicInfo>,
    channels: Vec<u16>,
    counts: Vec<u64>,
    bounds: Option<(u64, u64)>,
    chunk_bytes: u64,
    in_chunk: u64,
    /// Chunks finished and flushed so far.
    chunks: u64,
    buf: Vec<u8>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BagError + '_ {
    move |source| BagError::Io { path: path.to_owned(), source }
}

impl BagWriter {
    /// Creates the directory `dir` (which must not exist; its parents are created) and its MCAP
    /// file with a schema and a channel per topic, chunks of about `chunk_bytes`.
    pub fn create(dir: &Path, topics: Vec<TopicInfo>, chunk_bytes: u64) -> Result<BagWriter, BagError> {
        if dir.exists() {
            return Err(BagError::Exists(dir.to_owned()));
        }
        let base = dir
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty() && *n != "..")
            .ok_or_else(|| BagError::Name(dir.to_owned()))?;
        let file_name = format!("{base}_0.mcap");
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io(&path))?;
        let mcap_err = |path: &Path| {
            let path = path.to_owned();
            move |e: mcap::McapError| BagError::Mcap { path, message: e.to_string() }
        };
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("coverage-swarm ", env!("CARGO_PKG_VERSION"), " (mcap-rust)"))
            .compression(None)
            .chunk_size(None);
        let mut out = opts.create(BufWriter::with_capacity(1 << 16, file)).map_err(mcap_err(&path))?;
        let mut schemas: BTreeMap<&str, u16> = BTreeMap::new();
        let mut channels = Vec::with_capacity(topics.len());
        for t in &topics {
            let schema = match schemas.get(t.type_name) {
                Some(&id) => id,
                None => {
                    let text = ros2msg_definition(t.type_name)
                        .map_err(|source| BagError::Schema { topic: t.name.clone(), source })?;
                    let id = out.add_schema(t.type_name, "ros2msg", text.as_bytes()).map_err(mcap_err(&path))?;
                    schemas.insert(t.type_name, id);
                    id
                }
            };
            let hash =
                topic_type_hash(t.type_name).map_err(|source| BagError::Schema { topic: t.name.clone(), source })?;
            let meta = BTreeMap::from([
                ("offered_qos_profiles".to_owned(), offered_qos_profiles(std::slice::from_ref(&t.qos))),
                ("topic_type_hash".to_owned(), hash),
            ]);
            channels.push(out.add_channel(schema, &t.name, "cdr", &meta).map_err(mcap_err(&path))?);
        }
        Ok(BagWriter {
            dir: dir.to_owned(),
            file_name,
            path,
            out: Some(out),
            counts: vec![0; topics.len()],
            topics,
            channels,
            bounds: None,
            chunk_bytes: chunk_bytes.max(1),
            in_chunk: 0,
            chunks: 0,
            buf: Vec::new(),
        })
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn mcap_err(&self) -> impl FnOnce(mcap::McapError) -> BagError + '_ {
        move |e| BagError::Mcap { path: self.path.clone(), message: e.to_string() }
    }

    /// Writes one message of topic `topic` (an index into the topics given) at `log_time_ns`;
    /// `payload` is the CDR payload without the encapsulation header (what ros2-client's
    /// serializer produces). A chunk that reached its size is finished and flushed to the file.
    pub fn write(&mut self, topic: usize, log_time_ns: u64, payload: &[u8]) -> Result<(), BagError> {
        let channel_id = *self.channels.get(topic).ok_or(BagError::NoTopic(topic))?;
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_LE_HEADER);
        self.buf.extend_from_slice(payload);
        let header =
            mcap::records::MessageHeader { channel_id, sequence: 0, log_time: log_time_ns, publish_time: log_time_ns };
        let out = self.out.as_mut().expect("open until finish");
        if let Err(e) = out.write_to_known_channel(&header, &self.buf) {
            return Err(self.mcap_err()(e));
        }
        self.counts[topic] += 1;
        self.bounds =
            Some(self.bounds.map_or((log_time_ns, log_time_ns), |(a, b)| (a.min(log_time_ns), b.max(log_time_ns))));
        // Record opcode, length, message header and data.
        self.in_chunk += 9 + 22 + self.buf.len() as u64;
        if self.in_chunk >= self.chunk_bytes {
            self.in_chunk = 0;
            if let Err(e) = self.out.as_mut().expect("open until finish").flush() {
                return Err(self.mcap_err()(e));
            }
            self.chunks += 1;
            log::debug!("bag {}: chunk {} written", self.dir.display(), self.chunks);
        }
        Ok(())
    }

    /// The BagMetadata (version 9) of what was written, as a YAML mapping indented by `indent`.
    fn metadata_yaml(&self, indent: &str) -> String {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let total: u64 = self.counts.iter().sum();
        let i = indent;
        let mut s = String::new();
        s.push_str(&format!("{i}version: 9\n{i}storage_identifier: mcap\n"));
        s.push_str(&format!("{i}duration:\n{i}  nanoseconds: {}\n", end - start));
        s.push_str(&format!("{i}starting_time:\n{i}  nanoseconds_since_epoch: {start}\n"));
        s.push_str(&format!("{i}message_count: {total}\n{i}topics_with_message_count:\n"));
        for (t, c) in self.topics.iter().zip(&self.counts) {
            s.push_str(&format!("{i}  - topic_metadata:\n"));
            s.push_str(&format!("{i}      name: {}\n{i}      type: {}\n", t.name, t.type_name));
            s.push_str(&format!("{i}      serialization_format: cdr\n{i}      offered_qos_profiles:\n"));
            s.push_str(&qos_list_yaml(std::slice::from_ref(&t.qos), &format!("{i}        ")));
            let hash = topic_type_hash(t.type_name).unwrap_or_default();
            s.push_str(&format!("{i}      type_description_hash: {hash}\n{i}    message_count: {c}\n"));
        }
        s.push_str(&format!("{i}compression_format: \"\"\n{i}compression_mode: \"\"\n"));
        s.push_str(&format!("{i}relative_file_paths:\n{i}  - {}\n{i}files:\n", self.file_name));
        s.push_str(&format!("{i}  - path: {}\n", self.file_name));
        s.push_str(&format!("{i}    starting_time:\n{i}      nanoseconds_since_epoch: {start}\n"));
        s.push_str(&format!("{i}    duration:\n{i}      nanoseconds: {}\n", end - start));
        s.push_str(&format!("{i}    message_count: {total}\n"));
        s.push_str(&format!("{i}custom_data: ~\n{i}ros_distro: {ROS_DISTRO}\n"));
        s
    }

    /// Ends the bag: the `rosbag2` metadata record, the summary and footer, then `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        let serialized = self.metadata_yaml("");
        let meta = mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: BTreeMap::from([("serialized_metadata".to_owned(), serialized)]),
        };
        let mut out = self.out.take().expect("open until finish");
        let err = |e: mcap::McapError| BagError::Mcap { path: self.path.clone(), message: e.to_string() };
        out.write_metadata(&meta).map_err(err)?;
        out.finish().map_err(err)?;
        let mut file = out.into_inner();
        std::io::Write::flush(&mut file).map_err(io(&self.path))?;
        drop(file);
        let yaml = format!("rosbag2_bagfile_information:\n{}", self.metadata_yaml("  "));
        let meta_path = self.dir.join("metadata.yaml");
        std::fs::write(&meta_path, yaml).map_err(io(&meta_path))?;
        let (start_ns, end_ns) = self.bounds.unwrap_or((0, 0));
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        Ok(BagSummary {
            dir: self.dir.clone(),
            file: self.path.clone(),
            messages: self.counts.iter().sum(),
            counts: self.counts.clone(),
            start_ns,
            end_ns,
            bytes,
        })
    }
}

impl Drop for BagWriter {
    /// A bag dropped without [`BagWriter::finish`] (an error, a panic) still gets its summary
    /// from the MCAP writer; `metadata.yaml` only comes with `finish`.
    fn drop(&mut self) {
        if let Some(mut out) = self.out.take() {
            let _ = out.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::Rec;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("coverage-bag-writer-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_bag_has_metadata_and_the_messages_in_their_channels() {
        let dir = tmp("basic").join("run");
        let topics = vec![Rec::Clock.info(1), Rec::Pose(0).info(1)];
        let mut w = BagWriter::create(&dir, topics, 100).unwrap();
        w.write(0, 0, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        w.write(1, 20_000_000, &[9; 40]).unwrap();
        w.write(0, 20_000_000, &[2; 8]).unwrap();
        assert!(matches!(w.write(2, 0, &[]), Err(BagError::NoTopic(2))));
        let s = w.finish().unwrap();
        assert_eq!((s.messages, s.counts.clone(), s.start_ns, s.end_ns), (3, vec![2, 1], 0, 20_000_000));
        assert_eq!(s.file, dir.join("run_0.mcap"));
        let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        let v: serde_norway::Value = serde_norway::from_str(&yaml).unwrap();
        let info = &v["rosbag2_bagfile_information"];
        assert_eq!(info["version"], serde_norway::Value::from(9));
        assert_eq!(info["storage_identifier"], serde_norway::Value::from("mcap"));
        assert_eq!(info["message_count"], serde_norway::Value::from(3));
        assert_eq!(info["ros_distro"], serde_norway::Value::from("jazzy"));
        assert_eq!(info["relative_file_paths"][0], serde_norway::Value::from("run_0.mcap"));
        let t = &info["topics_with_message_count"][1];
        assert_eq!(t["topic_metadata"]["name"], serde_norway::Value::from("/robot_1/pose"));
        assert_eq!(t["topic_metadata"]["offered_qos_profiles"][0]["depth"], serde_norway::Value::from(16));
        assert_eq!(t["message_count"], serde_norway::Value::from(1));
        // The MCAP side, read back with the mcap crate.
        let bytes = std::fs::read(&s.file).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let stats = summary.stats.expect("statistics");
        assert_eq!((stats.message_count, stats.channel_count, stats.schema_count), (3, 2, 2));
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes).unwrap().map(Result::unwrap).collect();
        assert_eq!(msgs[1].channel.topic, "/robot_1/pose");
        assert_eq!(&msgs[1].data[..4], &CDR_LE_HEADER);
        assert_eq!(
            msgs[1].channel.metadata["topic_type_hash"],
            topic_type_hash("geometry_msgs/msg/PoseStamped").unwrap()
        );
        let schema = msgs[0].channel.schema.as_ref().unwrap();
        assert_eq!((schema.name.as_str(), schema.encoding.as_str()), ("rosgraph_msgs/msg/Clock", "ros2msg"));
        assert!(matches!(BagWriter::create(&dir, vec![], 1), Err(BagError::Exists(_))));
        let _ = std::fs::remove_dir_all(dir.parent().unwrap());
    }
}
