//! The record store of an experiment directory and the checks behind `--resume` and merging.
//!
//! A directory holds `manifest.json` (the config, the plan, its hash and the shard) and
//! `runs/<scenario>.jsonl`, one record per line. Lines are appended as runs finish, each with a
//! single write of the whole line, so a killed invocation keeps every finished run and at worst
//! leaves a truncated last line, which the reader skips and reports. When a shard is complete its
//! files are rewritten in run-list order (through a temporary file and a rename).
//!
//! Records are read one line at a time and never all at once: checking a directory keeps one bit
//! per run of the list, sorting a file 16 bytes per record of that file, and merging directories
//! 16 bytes per run (where its line is); the lines themselves are copied, not re-serialised.

use crate::experiment::{ExperimentPlan, RunId, RunList, Shard};
use crate::record::{RunRecord, Seeds, SweepValue};
use anyhow::{bail, Context, Result};
use coverage_core::config::{Config, SweepPoint};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead as _, Read as _, Seek as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The longest record line read (1 GiB); a longer line is an error naming its file and line.
pub const MAX_RECORD_BYTES: u64 = 1 << 30;

/// File name of the manifest in an experiment directory.
pub const MANIFEST: &str = "manifest.json";
const FORMAT: u32 = 1;

/// What an experiment directory holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: u32,
    /// FNV-1a (64 bit) of the canonical JSON of `config` and `plan`: one value per sweep.
    pub config_hash: String,
    pub shard: Shard,
    pub runs_total: usize,
    pub runs_in_shard: usize,
    pub plan: ExperimentPlan,
    pub config: Config,
}

impl Manifest {
    pub fn new(config: &Config, plan: &ExperimentPlan, shard: Shard, runs_total: usize, runs_in_shard: usize) -> Self {
        Manifest {
            format: FORMAT,
            config_hash: config_hash(config, plan),
            shard,
            runs_total,
            runs_in_shard,
            plan: plan.clone(),
            config: config.clone(),
        }
    }

    /// Reads `dir/manifest.json`, `None` if there is none.
    pub fn read(dir: &Path) -> Result<Option<Manifest>> {
        let p = dir.join(MANIFEST);
        match std::fs::read_to_string(&p) {
            Ok(t) => {
                let m: Manifest =
                    serde_json::from_str(&t).with_context(|| format!("{}: not a manifest", p.display()))?;
                if m.format != FORMAT {
                    bail!("{}: format {} (this swarm reads format {FORMAT})", p.display(), m.format);
                }
                Ok(Some(m))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", p.display())),
        }
    }

    /// Writes `dir/manifest.json` (through a temporary file and a rename).
    pub fn write(&self, dir: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        write_atomic(&dir.join(MANIFEST), text.as_bytes())
    }

    /// Fails, naming the first field that differs, unless `other` describes the same sweep.
    pub fn same_sweep(&self, other: &Manifest, here: &str, there: &str) -> Result<()> {
        if self.config_hash == other.config_hash {
            return Ok(());
        }
        let a = serde_json::json!({ "config": self.config, "plan": self.plan });
        let b = serde_json::json!({ "config": other.config, "plan": other.plan });
        let what = match first_difference(&a, &b, "") {
            Some((field, x, y)) => format!("{field} is {x} in {here} but {y} in {there}"),
            None => "the configs differ".into(),
        };
        bail!(
            "{here} and {there} belong to different sweeps (config hash {} vs {}): {what}",
            self.config_hash,
            other.config_hash
        )
    }
}

/// The hash that identifies a sweep: the config (its sweep included) and the plan, not the shard.
pub fn config_hash(config: &Config, plan: &ExperimentPlan) -> String {
    let bytes = serde_json::to_vec(&(config, plan)).expect("a config serialises");
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The first dotted path at which two JSON trees differ, with both values.
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<(String, String, String)> {
    use serde_json::Value;
    let join = |k: &str| if at.is_empty() { k.to_string() } else { format!("{at}.{k}") };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(p), Some(q)) => first_difference(p, q, &join(k)),
                (p, q) => Some((join(k), show(p), show(q))),
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            x.iter().zip(y).enumerate().find_map(|(i, (p, q))| first_difference(p, q, &format!("{at}[{i}]")))
        }
        _ if a == b => None,
        _ => Some((if at.is_empty() { "the manifest".into() } else { at.into() }, a.to_string(), b.to_string())),
    }
}

fn show(v: Option<&serde_json::Value>) -> String {
    v.map_or("absent".into(), |v| v.to_string())
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

/// The identifying fields of a record line (the rest of the line is skipped, not decoded).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct RecordHead {
    pub scenario: String,
    pub regions: usize,
    pub start: usize,
    #[serde(default)]
    pub sweep: BTreeMap<String, SweepValue>,
    pub seeds: Seeds,
    pub dt_s: f64,
    pub duration_s: f64,
}

/// Why a record belongs to no run of a sweep.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NotInSweep {
    #[error("scenario '{name}' is not in the sweep")]
    Scenario { name: String },
    #[error("swept values {values:?} are not a point of the sweep")]
    Point { values: BTreeMap<String, SweepValue> },
    #[error("ℓ = {regions} is not in the sweep")]
    Regions { regions: usize },
    #[error("start {start} is not in the sweep (starts 0..{starts})")]
    Start { start: usize, starts: usize },
}

/// Resolves records to runs of a sweep: names to indices, swept values to sweep points.
pub struct RunIndex<'a> {
    plan: &'a ExperimentPlan,
    points: &'a [SweepPoint],
    /// Sweep point by label (`density.gain=0.3,…`).
    by_label: HashMap<String, usize>,
}

fn label_of(values: &BTreeMap<String, SweepValue>) -> String {
    values.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(",")
}

impl<'a> RunIndex<'a> {
    pub fn new(plan: &'a ExperimentPlan, points: &'a [SweepPoint]) -> Self {
        let by_label = points.iter().enumerate().map(|(i, p)| (label_of(&p.values), i)).collect();
        RunIndex { plan, points, by_label }
    }

    /// The run a record belongs to, or why it belongs to none of this sweep.
    pub fn id(&self, r: &RecordHead) -> std::result::Result<RunId, NotInSweep> {
        let scenario = self
            .plan
            .scenarios
            .iter()
            .position(|s| *s == r.scenario)
            .ok_or_else(|| NotInSweep::Scenario { name: r.scenario.clone() })?;
        let point = match self.by_label.get(&label_of(&r.sweep)) {
            Some(&i) if self.points[i].values == r.sweep => Some(i),
            // Values equal as numbers but printed differently (0 and -0).
            _ => self.points.iter().position(|p| p.values == r.sweep),
        }
        .ok_or_else(|| NotInSweep::Point { values: r.sweep.clone() })?;
        if !self.plan.regions.contains(&r.regions) {
            return Err(NotInSweep::Regions { regions: r.regions });
        }
        if r.start >= self.plan.starts {
            return Err(NotInSweep::Start { start: r.start, starts: self.plan.starts });
        }
        Ok(RunId { point, scenario, regions: r.regions, start: r.start })
    }

    /// `scenario ℓ=3 start 7 [density.gain=0.3]`.
    pub fn describe(&self, id: RunId) -> String {
        let label = self.points.get(id.point).map(SweepPoint::label).unwrap_or_default();
        let name = self.plan.scenarios.get(id.scenario).map_or("?", String::as_str);
        let mut s = format!("{name} ℓ={} start {}", id.regions, id.start);
        if !label.is_empty() {
            s += &format!(" [{label}]");
        }
        s
    }
}

/// Where a line starts in its file: 1-based line number and byte offset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LineAt {
    pub no: usize,
    pub offset: u64,
}

/// Reads one line (without its newline) into `buf`; `Ok(None)` at the end of the file, else
/// whether the line ended with a newline. Longer than [`MAX_RECORD_BYTES`]: an error.
fn read_line(r: &mut impl std::io::BufRead, buf: &mut Vec<u8>, path: &Path, no: usize) -> Result<Option<bool>> {
    buf.clear();
    let n = r
        .by_ref()
        .take(MAX_RECORD_BYTES + 1)
        .read_until(b'\n', buf)
        .with_context(|| format!("reading {}", path.display()))?;
    if n == 0 {
        return Ok(None);
    }
    let terminated = buf.last() == Some(&b'\n');
    if terminated {
        buf.pop();
    }
    if buf.len() as u64 > MAX_RECORD_BYTES {
        bail!("{}:{no}: a line longer than {MAX_RECORD_BYTES} bytes is not a run record", path.display());
    }
    Ok(Some(terminated))
}

/// What [`scan_records`] calls for each record line: (where, the line, the line parsed as T).
pub type LineSink<'a, T> = dyn FnMut(LineAt, &[u8], T) -> Result<()> + 'a;

/// What [`Locations::visit`] calls for each recorded run: (position, file, line number, line).
pub type RecordVisitor<'a> = dyn FnMut(usize, &Path, usize, &[u8]) -> Result<()> + 'a;

/// Calls `f` with every non-blank line of a records file, parsed as `T`, in file order. A last
/// line without its newline that does not parse is skipped (an interrupted write) and its length
/// returned; any other line that does not parse is an error naming file and line.
pub fn scan_records<T: serde::de::DeserializeOwned>(path: &Path, f: &mut LineSink<'_, T>) -> Result<Option<usize>> {
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut r = std::io::BufReader::with_capacity(1 << 16, file);
    let mut buf = Vec::new();
    let (mut no, mut offset) = (0, 0u64);
    while let Some(terminated) = read_line(&mut r, &mut buf, path, no + 1)? {
        no += 1;
        let at = LineAt { no, offset };
        offset += buf.len() as u64 + u64::from(terminated);
        if buf.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        match serde_json::from_slice::<T>(&buf) {
            Ok(t) => f(at, &buf, t)?,
            Err(_) if !terminated => return Ok(Some(buf.len())),
            Err(e) => bail!("{}:{no}: not a run record: {e}", path.display()),
        }
    }
    Ok(None)
}

/// The `runs/*.jsonl` files of a directory, sorted by name (none if `runs/` does not exist).
pub fn run_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = dir.join("runs");
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&rd) {
        Ok(entries) => entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", rd.display())),
    };
    files.sort();
    Ok(files)
}

/// The warning for a truncated last line that a reader skipped.
pub fn warn_truncated(path: &Path, bytes: usize) {
    eprintln!("warning: {}: skipped a truncated last line ({bytes} bytes, an interrupted write)", path.display());
}

/// A set of run-list positions, one bit each.
pub struct RunSet {
    bits: Vec<u64>,
    count: usize,
}

impl RunSet {
    pub fn new(len: usize) -> RunSet {
        RunSet { bits: vec![0; len.div_ceil(64)], count: 0 }
    }

    /// Adds `pos`; false if it was there.
    pub fn insert(&mut self, pos: usize) -> bool {
        let (w, b) = (pos / 64, 1u64 << (pos % 64));
        let fresh = self.bits[w] & b == 0;
        self.bits[w] |= b;
        self.count += usize::from(fresh);
        fresh
    }

    pub fn contains(&self, pos: usize) -> bool {
        self.bits.get(pos / 64).is_some_and(|w| w & (1u64 << (pos % 64)) != 0)
    }

    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
}

/// Appends records to `runs/<scenario>.jsonl`, one write per line, from any thread.
pub struct RunWriter {
    dir: PathBuf,
    files: Mutex<HashMap<String, std::fs::File>>,
}

impl RunWriter {
    pub fn new(dir: &Path) -> Result<RunWriter> {
        let dir = dir.join("runs");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(RunWriter { dir, files: Mutex::new(HashMap::new()) })
    }

    /// Appends one record as one line (a single write of the line and its newline).
    pub fn append(&self, r: &RunRecord) -> Result<()> {
        let mut line = serde_json::to_vec(r)?;
        line.push(b'\n');
        let mut files = self.files.lock().map_err(|_| anyhow::anyhow!("a record writer panicked"))?;
        let f = match files.entry(r.scenario.clone()) {
            std::collections::hash_map::Entry::Occupied(o) => o.into_mut(),
            std::collections::hash_map::Entry::Vacant(v) => {
                let p = self.dir.join(format!("{}.jsonl", r.scenario));
                let f = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&p)
                    .with_context(|| format!("opening {}", p.display()))?;
                v.insert(f)
            }
        };
        f.write_all(&line).with_context(|| format!("writing {}/{}.jsonl", self.dir.display(), r.scenario))
    }
}

/// Removes every `runs/*.jsonl` of `dir`.
pub fn clear_runs(dir: &Path) -> Result<()> {
    run_files(dir)?.iter().try_for_each(|p| remove_if_present(p))
}

/// Rewrites every `runs/*.jsonl` of `dir` with its lines ordered by `position` (a record's
/// position in the run list), without a truncated last line; a file left without records is
/// removed. The lines are copied byte for byte.
pub fn sort_runs(dir: &Path, position: &dyn Fn(&RecordHead) -> Result<usize>) -> Result<()> {
    for path in run_files(dir)? {
        let mut lines: Vec<(usize, u64)> = Vec::new();
        scan_records(&path, &mut |at, _, head: RecordHead| {
            let pos = position(&head).with_context(|| format!("{}:{}", path.display(), at.no))?;
            lines.push((pos, at.offset));
            Ok(())
        })?;
        if lines.is_empty() {
            remove_if_present(&path)?;
            continue;
        }
        lines.sort_unstable();
        let tmp = path.with_extension("tmp");
        let mut src = LineSource::open(&path)?;
        let mut out =
            std::io::BufWriter::new(std::fs::File::create(&tmp).with_context(|| format!("writing {}", tmp.display()))?);
        let mut buf = Vec::new();
        for &(_, offset) in &lines {
            src.read_at(offset, &mut buf)?;
            buf.push(b'\n');
            out.write_all(&buf).with_context(|| format!("writing {}", tmp.display()))?;
        }
        out.into_inner().map_err(|e| e.into_error()).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    }
    Ok(())
}

fn remove_if_present(p: &Path) -> Result<()> {
    match std::fs::remove_file(p) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", p.display()))
        }
        _ => Ok(()),
    }
}

/// A records file read at given line offsets (forward reads reuse the buffer).
struct LineSource {
    path: PathBuf,
    reader: std::io::BufReader<std::fs::File>,
    pos: u64,
}

impl LineSource {
    fn open(path: &Path) -> Result<LineSource> {
        let f = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
        Ok(LineSource { path: path.to_path_buf(), reader: std::io::BufReader::with_capacity(1 << 16, f), pos: 0 })
    }

    /// The line at byte `offset` (without its newline) into `buf`.
    fn read_at(&mut self, offset: u64, buf: &mut Vec<u8>) -> Result<()> {
        let ctx = || format!("reading {}", self.path.display());
        if offset >= self.pos {
            self.reader.seek_relative((offset - self.pos) as i64).with_context(ctx)?;
        } else {
            self.reader.seek(std::io::SeekFrom::Start(offset)).with_context(ctx)?;
        }
        let terminated = read_line(&mut self.reader, buf, &self.path, 0)?;
        let Some(terminated) = terminated else { bail!("{}: changed while it was read", self.path.display()) };
        self.pos = offset + buf.len() as u64 + u64::from(terminated);
        Ok(())
    }
}

/// Where each run of a sweep's list is recorded, over one or several directories.
pub struct Locations {
    files: Vec<PathBuf>,
    /// Per run-list position; `file == u32::MAX`: not recorded.
    at: Vec<Loc>,
    found: usize,
}

#[derive(Clone, Copy)]
struct Loc {
    offset: u64,
    file: u32,
    /// 1-based line number (saturating), for messages.
    line: u32,
}

const NOWHERE: Loc = Loc { offset: 0, file: u32::MAX, line: 0 };

/// Finds every record of `dirs` in the run list, checking that each belongs to the sweep and
/// that no run appears twice (naming both lines). Truncated last lines are skipped with a warning.
pub fn locate(index: &RunIndex, list: &RunList, dirs: &[PathBuf]) -> Result<Locations> {
    let mut locs = Locations { files: Vec::new(), at: vec![NOWHERE; list.len()], found: 0 };
    for dir in dirs {
        for path in run_files(dir)? {
            let file = locs.files.len();
            let torn = scan_records(&path, &mut |at, _, head: RecordHead| {
                let belongs = index.id(&head).map_err(anyhow::Error::from).and_then(|id| {
                    list.position(id).ok_or_else(|| anyhow::anyhow!("{} is not in the run list", index.describe(id)))
                });
                let pos = belongs.map_err(|e| {
                    anyhow::anyhow!("{}:{}: the record does not belong to the sweep: {e}", path.display(), at.no)
                })?;
                let prev = locs.at[pos];
                if prev.file != u32::MAX {
                    bail!(
                        "run {} appears twice: {}:{} and {}:{} (is {} a copy of another shard?)",
                        index.describe(list.get(pos)),
                        locs.files[prev.file as usize].display(),
                        prev.line,
                        path.display(),
                        at.no,
                        dir.display()
                    );
                }
                let line = u32::try_from(at.no).unwrap_or(u32::MAX);
                locs.at[pos] = Loc { offset: at.offset, file: file as u32, line };
                locs.found += 1;
                Ok(())
            })?;
            if let Some(n) = torn {
                warn_truncated(&path, n);
            }
            locs.files.push(path);
        }
    }
    Ok(locs)
}

impl Locations {
    /// Number of runs recorded.
    pub fn found(&self) -> usize {
        self.found
    }

    /// Positions of the runs not recorded, in list order.
    pub fn missing(&self) -> impl Iterator<Item = usize> + '_ {
        self.at.iter().enumerate().filter(|(_, l)| l.file == u32::MAX).map(|(p, _)| p)
    }

    /// Calls `f(position, file, line number, line)` for every recorded run, in list order.
    pub fn visit(&self, f: &mut RecordVisitor<'_>) -> Result<()> {
        let mut sources: Vec<Option<LineSource>> = self.files.iter().map(|_| None).collect();
        let mut buf = Vec::new();
        for (pos, l) in self.at.iter().enumerate().filter(|(_, l)| l.file != u32::MAX) {
            let slot = &mut sources[l.file as usize];
            let src = match slot {
                Some(s) => s,
                None => slot.insert(LineSource::open(&self.files[l.file as usize])?),
            };
            src.read_at(l.offset, &mut buf)?;
            f(pos, &src.path, l.line as usize, &buf)?;
        }
        Ok(())
    }

    /// Writes every recorded run into `out/runs/<scenario>.jsonl` in list order (the lines copied
    /// byte for byte), one file per scenario of `scenarios`; other `*.jsonl` files there are removed.
    pub fn write_merged(&self, list: &RunList, out: &Path, scenarios: &[String]) -> Result<()> {
        let rd = out.join("runs");
        std::fs::create_dir_all(&rd).with_context(|| format!("creating {}", rd.display()))?;
        let paths: Vec<PathBuf> = scenarios.iter().map(|s| rd.join(format!("{s}.jsonl"))).collect();
        let mut writers: Vec<Option<std::io::BufWriter<std::fs::File>>> = paths.iter().map(|_| None).collect();
        self.visit(&mut |pos, _, _, line| {
            let s = list.get(pos).scenario;
            let w = match &mut writers[s] {
                Some(w) => w,
                slot => {
                    let tmp = paths[s].with_extension("tmp");
                    let f = std::fs::File::create(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
                    slot.insert(std::io::BufWriter::new(f))
                }
            };
            w.write_all(line)
                .and_then(|()| w.write_all(b"\n"))
                .with_context(|| format!("writing {}", paths[s].display()))
        })?;
        for (w, p) in writers.into_iter().zip(&paths) {
            match w {
                Some(w) => {
                    let tmp = p.with_extension("tmp");
                    w.into_inner().map_err(|e| e.into_error()).with_context(|| format!("writing {}", tmp.display()))?;
                    std::fs::rename(&tmp, p)
                        .with_context(|| format!("renaming {} to {}", tmp.display(), p.display()))?;
                }
                None => remove_if_present(p)?,
            }
        }
        for p in run_files(out)? {
            if !paths.contains(&p) {
                remove_if_present(&p)?;
            }
        }
        Ok(())
    }
}
