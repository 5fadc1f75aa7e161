//! Argument parsing and dispatch of the `swarm` command.

use crate::allocate::{allocation_report, to_text};
use crate::experiment::{ExperimentPlan, PreparedExperiment, RunId, RunList, Shard};
use crate::fig8::fig8_example;
use crate::figures::write_figures;
use crate::record::RunRecord;
use crate::runs::{
    clear_runs, locate, run_files, scan_records, sort_runs, warn_truncated, Locations, Manifest, RecordHead, RunIndex,
    RunSet, RunWriter,
};
use crate::summary::{
    confidence_markdown, to_markdown, Aggregate, Confidence, GroupResult, RecordStats, Summary, CI_LEVEL,
    PAPER_TABLE3_CLUSTERED, PAPER_TABLE3_UNIFORM,
};
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use coverage_core::config::Config;
use coverage_nodes::bag::headless::{BagTap, HeadlessBagOptions};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `println!` that ends the output quietly when standard output's reader has closed the pipe
/// (`swarm allocate | head`), where `println!` panics; in a function returning `Result`.
macro_rules! sayln {
    ($($t:tt)*) => {
        say(&format!("{}\n", format_args!($($t)*)))?
    };
}

#[derive(Parser, Debug)]
#[command(name = "swarm", version, about = "Two-layer persistent monitoring with a robotic sensor network")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Layer 1: K-means regions, convex hulls and the M-ACO allocation (with the exact optimum).
    Allocate {
        #[arg(long, default_value = "config/paper.yaml")]
        config: PathBuf,
        /// Scenario name (default: the config's first).
        #[arg(long)]
        scenario: Option<String>,
        /// ℓ (default: allocation.regions of the config).
        #[arg(long)]
        regions: Option<usize>,
        /// Base-station set index.
        #[arg(long, default_value_t = 0)]
        start: usize,
        /// Also write the report as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// The paper's evaluation: scenarios × ℓ × starts (× swept values), records, summary and figures.
    Experiment {
        #[arg(long, default_value = "config/paper.yaml")]
        config: PathBuf,
        /// Comma-separated scenario names (default: all of the config's).
        #[arg(long, value_delimiter = ',')]
        scenarios: Vec<String>,
        /// ℓ values: "1..6", "1,3,6" or "3" (default: experiment.regions of the config).
        #[arg(long)]
        regions: Option<String>,
        /// Number of base-station sets per (scenario, ℓ) (default: all the config has).
        #[arg(long)]
        starts: Option<usize>,
        /// Run length in seconds (default: simulation.duration_s).
        #[arg(long = "duration-s", conflicts_with = "duration")]
        duration_s: Option<f64>,
        /// Deprecated spelling of --duration-s.
        #[arg(long, hide = true)]
        duration: Option<f64>,
        /// Output directory.
        #[arg(long, default_value = "out/experiment")]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Skip the PNG figures.
        #[arg(long)]
        no_figures: bool,
        /// Run only slice K of N of the run list (K from 1; see docs/sweeps.md).
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Keep the runs already recorded in --out (same config and shard) and run the rest.
        #[arg(long)]
        resume: bool,
        /// Also record every run as a rosbag2 (MCAP) bag under OUT/bags/ (see docs/bags.md).
        #[arg(long)]
        bags: bool,
    },
    /// Re-draws the summary and figures from the records of one experiment directory, or merges
    /// the directories of a sweep's shards (checking that none is missing or twice).
    Figures {
        /// The config (default: the one in the directories' manifest, else config/paper.yaml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Experiment directory; repeat for the shards of one sweep.
        #[arg(long, default_value = "out/experiment")]
        dir: Vec<PathBuf>,
        /// Where to write the summary, figures and (when merging) the merged records
        /// (default: the --dir if there is one; needed with --bag).
        #[arg(long)]
        out: Option<PathBuf>,
        /// A rosbag2 bag of a run (its directory or its .mcap file), instead of --dir; repeat for
        /// several runs. Their records are written to OUT/runs/ first (see docs/bags.md).
        #[arg(long, conflicts_with = "dir")]
        bag: Vec<PathBuf>,
    },
    /// Adaptive layer 1, headless: robots lost (and returned) mid-run, ζ(t) with and without online
    /// re-allocation (see docs/adaptive.md).
    Adaptive {
        #[arg(long, default_value = "config/paper.yaml")]
        config: PathBuf,
        #[arg(long, default_value = "clustered-heterogeneous")]
        scenario: String,
        /// ℓ (default: allocation.regions of the config).
        #[arg(long)]
        regions: Option<usize>,
        /// Number of base-station sets (default: all the config has).
        #[arg(long)]
        starts: Option<usize>,
        /// Run length in seconds (default: simulation.duration_s).
        #[arg(long = "duration-s")]
        duration_s: Option<f64>,
        #[arg(long, default_value = "out/adaptive")]
        out: PathBuf,
        /// Skip the PNG figures.
        #[arg(long)]
        no_figures: bool,
        /// Run experiment (d) instead: every scenario with the automatic ℓ of each start.
        #[arg(long)]
        auto_l: bool,
        /// Run experiment (c) instead: the targeted grids replaced mid-run by those of this target
        /// set of the config (e.g. `uniform`).
        #[arg(long)]
        holes: Option<String>,
        /// When the grids are replaced (with --holes).
        #[arg(long = "holes-at-s", default_value_t = 60.0)]
        holes_at_s: f64,
        /// Run experiment (e) instead: a mission with batteries (the config's `adaptive.battery`,
        /// turned on), without batteries, with the static plan and with re-allocation.
        #[arg(long)]
        battery: bool,
    },
    /// Starts the nodes of a ROS 2 YAML launch spec and supervises them (see docs/launch.md).
    Launch {
        /// The launch spec (YAML).
        file: PathBuf,
        /// Launch arguments, each `name:=value`.
        args: Vec<String>,
        /// Milliseconds between SIGINT and SIGKILL when stopping (default: $LAUNCH_GRACE_MS, else 5000).
        #[arg(long)]
        grace_ms: Option<u64>,
        /// Print the resolved command lines and exit without starting anything.
        #[arg(long)]
        dry_run: bool,
    },
}

/// Parses "1..6", "2..=4", "1,3,6" or "3": at most `limits::MAX_REGION_VALUES` values, each ℓ at
/// most `limits::MAX_ROBOTS` (checked before the list is built).
pub fn parse_regions(s: &str) -> Result<Vec<usize>> {
    use coverage_core::config::limits::{MAX_REGION_VALUES, MAX_ROBOTS};
    let bad = || format!("--regions '{s}': expected a range like 1..6, a list like 1,3,6, or a number");
    let s = s.trim();
    let v: Vec<usize> = if let Some((a, b)) = s.split_once("..") {
        let a: usize = a.trim().parse().with_context(bad)?;
        let b: usize = b.trim().trim_start_matches('=').parse().with_context(bad)?;
        if a > b {
            bail!("--regions '{s}': the range is empty");
        }
        if b - a >= MAX_REGION_VALUES {
            bail!("--regions '{s}': {} values, above the limit {MAX_REGION_VALUES} (see docs/limits.md)", b - a + 1);
        }
        (a..=b).collect()
    } else {
        s.split(',').map(|x| x.trim().parse::<usize>().with_context(bad)).collect::<Result<_>>()?
    };
    if v.is_empty() || v.contains(&0) {
        bail!("--regions '{s}': ℓ must be ≥ 1");
    }
    if v.len() > MAX_REGION_VALUES {
        bail!("--regions '{s}': {} values, above the limit {MAX_REGION_VALUES} (see docs/limits.md)", v.len());
    }
    if let Some(l) = v.iter().find(|&&l| l > MAX_ROBOTS) {
        bail!("--regions '{s}': ℓ = {l} is above the limit {MAX_ROBOTS} (ℓ ≤ n ≤ {MAX_ROBOTS} robots)");
    }
    Ok(v)
}

fn load(path: &Path) -> Result<Config> {
    Config::load(path).map_err(anyhow::Error::new)
}

/// Runs the command line `args` (including the program name).
pub fn run<I, T>(args: I) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    // clap prints its own usage errors (exit code 2) and help/version (exit code 0).
    let cli = Cli::try_parse_from(args).unwrap_or_else(|e| e.exit());
    match cli.command {
        Command::Allocate { config, scenario, regions, start, json } => {
            let cfg = load(&config)?;
            let name = scenario.unwrap_or_else(|| cfg.scenarios[0].name.clone());
            if start >= cfg.start_count() {
                bail!("--start {start}: the config has base sets 0..{}", cfg.start_count());
            }
            let l = match regions {
                Some(l) => l,
                None => {
                    let (l, auto) = coverage_core::auto_l::resolve(&cfg, &name, start)?;
                    if let Some(a) = auto {
                        say(&crate::allocate::auto_text(&a))?;
                    }
                    l
                }
            };
            let r = allocation_report(&cfg, &name, l, start)?;
            say(&to_text(&r))?;
            if let Some(p) = json {
                write_json(&p, &r)?;
                sayln!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Experiment {
            config,
            scenarios,
            regions,
            starts,
            duration_s,
            duration,
            out,
            threads,
            no_figures,
            shard,
            resume,
            bags,
        } => {
            if duration.is_some() {
                eprintln!("warning: --duration is deprecated; use --duration-s");
            }
            let cfg = load(&config)?;
            let plan = ExperimentPlan {
                scenarios: if scenarios.is_empty() {
                    cfg.scenarios.iter().map(|s| s.name.clone()).collect()
                } else {
                    scenarios
                },
                regions: match regions {
                    Some(s) => parse_regions(&s)?,
                    None => cfg.experiment.regions.clone(),
                },
                starts: starts.unwrap_or(cfg.start_count()),
                duration_s: duration_s.or(duration),
            };
            if let Some(d) = plan.duration_s {
                if !(d.is_finite() && d >= cfg.simulation.dt_s) {
                    bail!("--duration-s {d}: must be a number of seconds ≥ dt_s ({})", cfg.simulation.dt_s);
                }
            }
            let n = cfg.robot_sets.values().map(|r| r.radii_m.len()).max().unwrap_or(0);
            coverage_core::config::check_run_length(
                "--duration-s",
                plan.duration_s.unwrap_or(cfg.simulation.duration_s),
                cfg.simulation.dt_s,
                n,
            )?;
            let shard = match shard {
                Some(s) => Shard::parse(&s)?,
                None => Shard::ALL,
            };
            if let Some(t) = threads {
                if t == 0 {
                    bail!("--threads 0: need at least one thread");
                }
                rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("--threads")?;
            }
            let opts = ExperimentOptions { out, figures: !no_figures, shard, resume, bags };
            experiment(&cfg, &plan, &opts)
        }
        Command::Adaptive {
            config,
            scenario,
            regions,
            starts,
            duration_s,
            out,
            no_figures,
            auto_l,
            holes,
            holes_at_s,
            battery,
        } => {
            let cfg = load(&config)?;
            let l = match regions {
                Some(l) => l,
                None => coverage_core::auto_l::resolve(&cfg, &scenario, 0)?.0,
            };
            let starts = starts.unwrap_or(cfg.start_count());
            if starts == 0 || starts > cfg.start_count() {
                bail!("--starts {starts}: must be between 1 and the config's {} base sets", cfg.start_count());
            }
            let d = duration_s.unwrap_or(cfg.simulation.duration_s);
            if !(d.is_finite() && d >= cfg.simulation.dt_s) {
                bail!("--duration-s {d}: must be a number of seconds ≥ dt_s ({})", cfg.simulation.dt_s);
            }
            let n = cfg.robot_sets.values().map(|r| r.radii_m.len()).max().unwrap_or(0);
            coverage_core::config::check_run_length("--duration-s", d, cfg.simulation.dt_s, n)?;
            let t0 = Instant::now();
            if auto_l {
                let rows = crate::adaptive::run_auto_l(&cfg, starts, d)?;
                let md = crate::adaptive::auto_l_markdown(&rows, d);
                std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
                std::fs::write(out.join("auto-l-summary.md"), &md)?;
                say(&md)?;
                sayln!("wrote {} in {:.1} s", out.join("auto-l-summary.md").display(), t0.elapsed().as_secs_f64());
                return Ok(());
            }
            if battery {
                let x = crate::adaptive::run_battery(&cfg, &scenario, l, starts, d)?;
                let files = crate::adaptive::write_battery(&x, &scenario, l, &out, !no_figures)?;
                say(&crate::adaptive::battery_markdown(&x, &scenario, l))?;
                sayln!("wrote {} files to {} in {:.1} s", files.len(), out.display(), t0.elapsed().as_secs_f64());
                return Ok(());
            }
            if let Some(set) = holes {
                let (x, h) = crate::adaptive::run_holes(&cfg, &scenario, l, starts, d, &set, holes_at_s)?;
                let files = crate::adaptive::write_holes(&x, &h, &scenario, l, &out, !no_figures)?;
                print!("{}", crate::adaptive::holes_markdown(&x, &h, &scenario, l));
                println!("wrote {} files to {} in {:.1} s", files.len(), out.display(), t0.elapsed().as_secs_f64());
                return Ok(());
            }
            let results = crate::adaptive::run_experiments(&cfg, &scenario, l, starts, d)?;
            let files = crate::adaptive::write_results(&results, &cfg, &scenario, l, &out, !no_figures)?;
            say(&crate::adaptive::summary_markdown(&results, &scenario, l, &cfg))?;
            sayln!("wrote {} files to {} in {:.1} s", files.len(), out.display(), t0.elapsed().as_secs_f64());
            Ok(())
        }
        Command::Figures { config, dir, out, bag } if !bag.is_empty() => {
            let Some(out) = out else {
                bail!("--out: give the directory for the records, summary and figures of the --bag runs")
            };
            let _ = dir;
            let cfg = load(config.as_deref().unwrap_or(Path::new("config/paper.yaml")))?;
            figures_from_bags(&cfg, &bag, &out)
        }
        Command::Figures { config, dir, out, .. } => figures(config.as_deref(), &dir, out.as_deref()),
        Command::Launch { file, args, grace_ms, dry_run } => launch(&file, &args, grace_ms, dry_run),
    }
}

fn launch(file: &Path, args: &[String], grace_ms: Option<u64>, dry_run: bool) -> Result<()> {
    let cli_args = crate::launch::parse_cli_args(args)?;
    let plan = crate::launch::load(file, &cli_args)?;
    let programs = crate::launch::resolve_programs(&plan, &crate::launch::search_dirs())?;
    let opts = crate::launch::run::RunOptions::from_env(grace_ms)?;
    if dry_run {
        for (node, program) in plan.nodes.iter().zip(&programs) {
            sayln!("[{}] {}", node.label, crate::launch::display_command(program, node));
        }
        return Ok(());
    }
    if plan.nodes.is_empty() {
        bail!("{}: no nodes to start", file.display());
    }
    crate::launch::run::run(&plan, &programs, &opts)
}

fn write_json<T: serde::Serialize>(path: &Path, v: &T) -> Result<()> {
    if let Some(d) = path.parent() {
        if !d.as_os_str().is_empty() {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
    }
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    serde_json::to_writer_pretty(std::io::BufWriter::new(f), v).with_context(|| format!("writing {}", path.display()))
}

fn write_summary(dir: &Path, s: &Summary) -> Result<()> {
    write_json(&dir.join("summary.json"), s)?;
    std::fs::write(dir.join("summary.md"), to_markdown(s))
        .with_context(|| format!("writing {}/summary.md", dir.display()))
}

/// Where and how `swarm experiment` writes.
struct ExperimentOptions {
    out: PathBuf,
    figures: bool,
    shard: Shard,
    resume: bool,
    bags: bool,
}

/// One progress line per 5 % of a shard's runs when stderr is not a terminal (batch logs), a bar
/// when it is.
struct Progress {
    label: String,
    total: usize,
    resumed: usize,
    done: std::sync::atomic::AtomicUsize,
    t0: Instant,
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    fn new(label: String, total: usize, resumed: usize) -> Progress {
        use std::io::IsTerminal as _;
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} {elapsed_precise} [{bar:40}] {pos}/{len} runs  eta {eta}  {msg}",
                )
                .expect("static template")
                .progress_chars("=> "),
            );
            bar.set_prefix(label.clone());
            bar.set_position(resumed as u64);
            bar
        });
        Progress { label, total, resumed, done: resumed.into(), t0: Instant::now(), bar }
    }

    fn tick(&self, r: &RunRecord) {
        let done = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if let Some(bar) = &self.bar {
            bar.set_message(format!("{} ℓ={} start {}", r.scenario, r.regions, r.start));
            bar.inc(1);
            return;
        }
        let step = (self.total / 20).max(1);
        if done.is_multiple_of(step) || done == self.total {
            let t = self.t0.elapsed().as_secs_f64();
            let new = done - self.resumed;
            let eta = if new > 0 { t / new as f64 * (self.total - done) as f64 } else { 0.0 };
            eprintln!(
                "{}: {done}/{} runs ({} resumed), {t:.1} s, eta {eta:.0} s",
                self.label, self.total, self.resumed
            );
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

fn experiment(cfg: &Config, plan: &ExperimentPlan, opts: &ExperimentOptions) -> Result<()> {
    let out = &opts.out;
    let points = cfg.sweep_points()?;
    let list = RunList::new(plan, points.len());
    let ex = PreparedExperiment::new(points, plan)?;
    let mine = list.shard_len(opts.shard);
    let manifest = Manifest::new(cfg, plan, opts.shard, list.len(), mine);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let index = RunIndex::new(plan, &ex.points);
    let position = |h: &RecordHead| -> Result<usize> {
        index.id(h).ok().and_then(|id| list.position(id)).context("the record does not belong to this sweep")
    };
    let (done, clean) =
        if opts.resume { resumable(out, &manifest, &ex, &index, &list)? } else { (RunSet::new(list.len()), false) };
    if !clean {
        // Start from exactly the kept records: without --resume none, with it the files sorted
        // without a truncated last line. Then append.
        if opts.resume {
            sort_runs(out, &position)?;
        } else {
            clear_runs(out)?;
        }
    }
    manifest.write(out)?;
    let todo = mine - done.len();
    let label = if opts.shard == Shard::ALL { "experiment".to_string() } else { format!("shard {}", opts.shard) };
    let sweep = if ex.points.len() > 1 || !ex.points[0].values.is_empty() {
        format!(" × {} sweep point(s)", ex.points.len())
    } else {
        String::new()
    };
    let threads = rayon::current_num_threads();
    eprintln!(
        "{label}: {mine} of {} runs ({} scenario(s) × ℓ {:?} × {} start(s){sweep}), {} already recorded, {todo} to run on {threads} thread(s)",
        list.len(),
        plan.scenarios.len(),
        plan.regions,
        plan.starts,
        done.len(),
    );
    let progress = Progress::new(label.clone(), mine, done.len());
    let writer = RunWriter::new(out)?;
    let t0 = Instant::now();
    let mut sim_s = 0.0;
    let runs = list.shard(opts.shard).filter(|(pos, _)| !done.contains(*pos)).map(|(_, id)| id);
    let mut sink = |id: RunId, r: RunRecord| -> Result<()> {
        writer.append(&r)?;
        progress.tick(&r);
        sim_s += ex.duration_s(id.point);
        Ok(())
    };
    if opts.bags {
        let dir = out.join("bags");
        if !opts.resume && dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("removing the earlier bags in {}", dir.display()))?;
        }
        let tap = BagTap {
            options: HeadlessBagOptions::new(dir.clone()),
            duration_s: plan.duration_s,
            points: ex.points.len(),
        };
        ex.run_all_tapped(runs, threads, &tap, &mut sink)?;
        eprintln!("{label}: a bag of every run in {}", dir.display());
    } else {
        ex.run_all(runs, threads, &mut sink)?;
    }
    progress.finish();
    let wall = t0.elapsed().as_secs_f64();
    if todo > 0 {
        sort_runs(out, &position)?;
    }
    if todo == 0 {
        eprintln!("{label}: nothing left to run; records in {}", out.join("runs").display());
    } else {
        eprintln!(
            "{label}: {todo} runs in {wall:.1} s wall ({:.0}× real time overall); records in {}",
            sim_s / wall.max(1e-9),
            out.join("runs").display()
        );
    }
    if opts.shard != Shard::ALL {
        eprintln!(
            "{label} complete; when every shard is, merge: swarm figures --dir <shard dir> ... --out <merged dir>"
        );
        return Ok(());
    }
    let locs = locate(&index, &list, std::slice::from_ref(out))?;
    report(out, &ex.points, plan, &list, &locs, opts.figures)
}

/// The runs of `out` that `--resume` keeps, after checking that `out` was written by the same
/// config, plan and shard; and whether its files already hold exactly them, in run-list order.
fn resumable(
    out: &Path,
    manifest: &Manifest,
    ex: &PreparedExperiment,
    index: &RunIndex,
    list: &RunList,
) -> Result<(RunSet, bool)> {
    let here = format!("--out {}", out.display());
    let files = run_files(out)?;
    match Manifest::read(out)? {
        Some(old) => {
            old.same_sweep(manifest, &here, "this invocation")?;
            if old.shard != manifest.shard {
                bail!(
                    "{here}: shard is {} there but --shard {} here (give each shard its own --out)",
                    old.shard,
                    manifest.shard
                );
            }
        }
        None => {
            for f in &files {
                let mut any = false;
                scan_records(f, &mut |_, _, _: RecordHead| {
                    any = true;
                    Ok(())
                })?;
                if any {
                    bail!("{here}: has records but no {} to check them against; cannot resume", crate::runs::MANIFEST);
                }
            }
        }
    }
    let mut done = RunSet::new(list.len());
    let mut clean = true;
    for f in &files {
        let mut last = None;
        let torn = scan_records(f, &mut |at, _, r: RecordHead| {
            let at = format!("{}:{}", f.display(), at.no);
            let id =
                index.id(&r).map_err(|e| anyhow::anyhow!("{at}: the record does not belong to this sweep: {e}"))?;
            let pos = list.position(id).context("a run of the sweep is in its run list")?;
            if !manifest.shard.contains(pos) {
                bail!("{at}: run {} is not in shard {}", index.describe(id), manifest.shard);
            }
            let seeds = ex.seeds(id);
            let dt = ex.points[id.point].config.simulation.dt_s;
            let mismatch = if r.seeds != seeds {
                Some(("seeds", format!("{:?}", r.seeds), format!("{seeds:?}")))
            } else if r.duration_s != ex.duration_s(id.point) {
                Some(("duration_s", r.duration_s.to_string(), ex.duration_s(id.point).to_string()))
            } else if r.dt_s != dt {
                Some(("dt_s", r.dt_s.to_string(), dt.to_string()))
            } else {
                None
            };
            if let Some((field, a, b)) = mismatch {
                bail!("{at}: run {}: {field} is {a} in the record but {b} in this sweep", index.describe(id));
            }
            if !done.insert(pos) {
                bail!("{at}: run {} is recorded twice", index.describe(id));
            }
            clean &= last < Some(pos);
            last = Some(pos);
            Ok(())
        })?;
        if let Some(n) = torn {
            warn_truncated(f, n);
            clean = false;
        }
    }
    Ok((done, clean))
}

/// `density.gain=0.3,allocation.kmeans_seed=5` as a directory name.
fn dir_label(label: &str) -> String {
    label.chars().map(|c| if c.is_ascii_alphanumeric() || "._=,-".contains(c) { c } else { '_' }).collect()
}

/// The paper's Table 3 totals for a scenario of `cfg` whose target set has a counterpart there.
fn paper_totals(cfg: &Config, name: &str) -> Option<Vec<f64>> {
    cfg.scenario(name).and_then(|s| cfg.target_sets.get(&s.targets)).and_then(|t| {
        if t.uniform.is_some() {
            Some(PAPER_TABLE3_UNIFORM.to_vec())
        } else if t.clustered.is_some() {
            Some(PAPER_TABLE3_CLUSTERED.to_vec())
        } else {
            None
        }
    })
}

/// A record line's summary fields, or an error naming the line.
fn stats_of(path: &Path, line_no: usize, line: &[u8]) -> Result<RecordStats> {
    serde_json::from_slice(line).with_context(|| format!("{}:{line_no}: not a run record", path.display()))
}

/// The first record of a group and ℓ, for Fig. 5 (its regions), without its samples.
fn representative(path: &Path, line_no: usize, line: &[u8]) -> Result<RunRecord> {
    let mut r: RunRecord =
        serde_json::from_slice(line).with_context(|| format!("{}:{line_no}: not a run record", path.display()))?;
    r.samples = Default::default();
    Ok(r)
}

/// Streams records twice through an [`Aggregate`]; `visit` calls its argument with (group,
/// file, line number, line) for every record, in the same order each time. Returns the results
/// per group and, per group, the first record of each ℓ (without samples) for Fig. 5.
fn aggregate(
    groups: Vec<(String, Option<Vec<f64>>)>,
    collision_distance_m: &[f64],
    visit: &dyn Fn(&mut crate::runs::RecordVisitor<'_>) -> Result<()>,
) -> Result<Aggregated> {
    let mut reps: Vec<Vec<RunRecord>> = groups.iter().map(|_| Vec::new()).collect();
    let mut safety: Vec<crate::safety::SafetyAcc> =
        collision_distance_m.iter().map(|&d| crate::safety::SafetyAcc::new(d)).collect();
    let mut agg = Aggregate::new(groups);
    for pass in 0..2 {
        if pass == 1 {
            agg.second_pass();
        }
        visit(&mut |g, path, no, line| {
            let st = stats_of(path, no, line)?;
            if agg.is_new(g, st.regions) {
                reps[g].push(representative(path, no, line)?);
            }
            if pass == 0 {
                safety[g].add(&st);
            }
            agg.add(g, &st).map_err(|e| anyhow::anyhow!("{}:{no}: {e}", path.display()))
        })?;
    }
    for r in &mut reps {
        r.sort_by_key(|r| r.regions);
    }
    Ok(Aggregated { results: agg.finish()?, reps, safety })
}

/// What [`aggregate`] found: per group, the summary and confidence intervals, the first record of
/// each ℓ (without samples) for Fig. 5, and the safety filter's counts.
struct Aggregated {
    results: Vec<Option<GroupResult>>,
    reps: Vec<Vec<RunRecord>>,
    safety: Vec<crate::safety::SafetyAcc>,
}

/// Summary, confidence intervals and figures of a complete sweep whose records `locs` finds.
/// Without a sweep this is exactly what `swarm experiment` always wrote; with one, every sweep
/// point gets its own section ("scenario [values]") and its own figure directory under `figures/`.
fn report(
    out: &Path,
    points: &[coverage_core::config::SweepPoint],
    plan: &ExperimentPlan,
    list: &RunList,
    locs: &Locations,
    figures: bool,
) -> Result<()> {
    let swept = points.len() > 1 || !points[0].values.is_empty();
    let ns = plan.scenarios.len();
    let groups: Vec<(String, Option<Vec<f64>>)> =
        points.iter().flat_map(|p| plan.scenarios.iter().map(|s| (s.clone(), paper_totals(&p.config, s)))).collect();
    let d: Vec<f64> =
        points.iter().flat_map(|p| plan.scenarios.iter().map(|_| p.config.control.cbf.collision_distance_m)).collect();
    let Aggregated { results, reps, safety: accs } = aggregate(groups, &d, &|f| {
        locs.visit(&mut |pos, path, no, line| {
            let id = list.get(pos);
            f(id.point * ns + id.scenario, path, no, line)
        })
    })?;
    let mut summary = Summary { runs: 0, scenarios: Vec::new() };
    let mut ci = Confidence { level: CI_LEVEL, scenarios: Vec::new() };
    let mut safety = crate::safety::SafetyReport { scenarios: Vec::new() };
    let mut per_point = Vec::new();
    for (k, p) in points.iter().enumerate() {
        let mut s = Summary { runs: 0, scenarios: Vec::new() };
        let mut fig5: Vec<(String, Vec<RunRecord>)> = Vec::new();
        for g in k * ns..(k + 1) * ns {
            let Some(r) = &results[g] else { continue };
            s.runs += r.records;
            s.scenarios.push(r.summary.clone());
            fig5.push((r.summary.name.clone(), reps[g].clone()));
            let (mut sc, mut c) = (r.summary.clone(), r.confidence.clone());
            if swept {
                sc.name = format!("{} [{}]", sc.name, p.label());
                c.name = sc.name.clone();
            }
            safety.scenarios.push(accs[g].named(&sc.name));
            summary.scenarios.push(sc);
            ci.scenarios.push(c);
        }
        summary.runs += s.runs;
        per_point.push((s, fig5));
    }
    write_summary(out, &summary)?;
    write_json(&out.join("confidence.json"), &ci)?;
    std::fs::write(out.join("confidence.md"), confidence_markdown(&ci))
        .with_context(|| format!("writing {}/confidence.md", out.display()))?;
    write_json(&out.join("safety.json"), &safety)?;
    std::fs::write(out.join("safety.md"), crate::safety::to_markdown(&safety))
        .with_context(|| format!("writing {}/safety.md", out.display()))?;
    eprintln!(
        "summary in {}, confidence intervals in {}, safety filter in {}",
        out.join("summary.md").display(),
        out.join("confidence.md").display(),
        out.join("safety.md").display()
    );
    if figures {
        for (p, (s, fig5)) in points.iter().zip(&per_point) {
            let dir = if swept { out.join("figures").join(dir_label(&p.label())) } else { out.join("figures") };
            let ex = fig8_example(&p.config)?;
            let files = write_figures(&p.config, s, fig5, ex.as_ref(), &dir)?;
            eprintln!("wrote {} figures to {}", files.len(), dir.display());
        }
    }
    Ok(())
}

/// `swarm figures` on a directory without a manifest: summary and figures of what is there, one
/// group per records file (in the config's scenario order), records in file order.
fn figures_unmanaged(cfg: &Config, dir: &Path, out: &Path) -> Result<()> {
    if !dir.join("runs").is_dir() {
        bail!("reading {} (run `swarm experiment --out {}` first)", dir.join("runs").display(), dir.display());
    }
    // Each file's scenario is that of its first record; empty files are left out.
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for path in run_files(dir)? {
        let mut name = None;
        let torn = scan_records(&path, &mut |_, _, h: RecordHead| {
            name.get_or_insert(h.scenario);
            Ok(())
        })?;
        if let Some(n) = torn {
            warn_truncated(&path, n);
        }
        if let Some(name) = name {
            files.push((name, path));
        }
    }
    // Panels follow the config's scenario order, as `swarm experiment` draws them.
    files.sort_by_key(|(name, _)| cfg.scenarios.iter().position(|s| &s.name == name).unwrap_or(usize::MAX));
    let groups = files.iter().map(|(name, _)| (name.clone(), paper_totals(cfg, name))).collect();
    let d = vec![cfg.control.cbf.collision_distance_m; files.len()];
    let Aggregated { results, reps, .. } = aggregate(groups, &d, &|f| {
        for (g, (_, path)) in files.iter().enumerate() {
            scan_records(path, &mut |at, line, _: serde::de::IgnoredAny| f(g, path, at.no, line))?;
        }
        Ok(())
    })?;
    let mut summary = Summary { runs: 0, scenarios: Vec::new() };
    let mut fig5 = Vec::new();
    for (r, reps) in results.into_iter().zip(reps) {
        let Some(r) = r else { continue };
        summary.runs += r.records;
        fig5.push((r.summary.name.clone(), reps));
        summary.scenarios.push(r.summary);
    }
    write_summary(out, &summary)?;
    let ex = fig8_example(cfg)?;
    let files = write_figures(cfg, &summary, &fig5, ex.as_ref(), &out.join("figures"))?;
    sayln!("wrote {} figures to {}", files.len(), out.join("figures").display());
    Ok(())
}

/// `swarm figures --bag`: the run record of each bag (read back from its messages) into
/// `out/runs/`, then summary and figures of those records as of a directory without manifest.
/// A bag cut short (a killed recorder) is refused: a summary needs complete runs.
fn figures_from_bags(cfg: &Config, bags: &[PathBuf], out: &Path) -> Result<()> {
    let mut records = Vec::with_capacity(bags.len());
    for b in bags {
        let run = coverage_nodes::bag::read::read_run(b).with_context(|| format!("--bag {}", b.display()))?;
        if let Some(why) = &run.truncated {
            bail!("--bag {}: the bag is cut short ({why}); a summary needs complete runs", b.display());
        }
        records.push(run.record);
    }
    let order = |r: &RunRecord| cfg.scenarios.iter().position(|s| s.name == r.scenario).unwrap_or(usize::MAX);
    records
        .sort_by(|a, b| (order(a), &a.scenario, a.regions, a.start).cmp(&(order(b), &b.scenario, b.regions, b.start)));
    if out.exists() && Manifest::read(out)?.is_some() {
        bail!(
            "--out {}: holds an experiment's records ({}), which --bag would replace; give another directory",
            out.display(),
            crate::runs::MANIFEST
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    clear_runs(out)?;
    let writer = RunWriter::new(out)?;
    for r in &records {
        writer.append(r)?;
    }
    drop(writer);
    sayln!("read {} run(s) from bags into {}", records.len(), out.join("runs").display());
    figures_unmanaged(cfg, out, out)
}

/// `swarm figures`: one directory, or the shard directories of one sweep merged.
fn figures(config: Option<&Path>, dirs: &[PathBuf], out: Option<&Path>) -> Result<()> {
    // A shard directory that does not exist (its job failed before it wrote anything) holds no
    // runs: they are reported missing below, with the others.
    let absent: Vec<bool> = dirs.iter().map(|d| !d.exists()).collect();
    let manifests: Vec<Option<Manifest>> =
        dirs.iter().zip(&absent).map(|(d, &a)| if a { Ok(None) } else { Manifest::read(d) }).collect::<Result<_>>()?;
    if absent.iter().all(|a| *a) {
        bail!("--dir {}: does not exist", dirs[0].display());
    }
    if manifests.iter().all(Option::is_none) {
        // A directory written before manifests existed: summarise what is there.
        if dirs.len() > 1 {
            bail!(
                "--dir: {} has no {}; only directories with one can be merged",
                dirs[0].display(),
                crate::runs::MANIFEST
            );
        }
        let cfg = load(config.unwrap_or(Path::new("config/paper.yaml")))?;
        return figures_unmanaged(&cfg, &dirs[0], out.unwrap_or(&dirs[0]));
    }
    let mut ms: Vec<(&PathBuf, Manifest)> = Vec::new();
    for ((d, m), &a) in dirs.iter().zip(manifests).zip(&absent) {
        match m {
            Some(m) => ms.push((d, m)),
            None if a => eprintln!("warning: --dir {} does not exist: its runs count as missing", d.display()),
            None => bail!("--dir {}: has no {}", d.display(), crate::runs::MANIFEST),
        }
    }
    let out = match out {
        Some(o) => o.to_path_buf(),
        None if dirs.len() == 1 => dirs[0].clone(),
        None => {
            bail!("--out: give the directory for the merged records, summary and figures when merging several --dir")
        }
    };
    let (first_dir, first) = &ms[0];
    let name = |d: &Path| format!("--dir {}", d.display());
    for (d, m) in ms.iter().skip(1) {
        first.same_sweep(m, &name(first_dir), &name(d))?;
    }
    if let Some(c) = config {
        let cfg = load(c)?;
        let given = Manifest::new(&cfg, &first.plan, Shard::ALL, 0, 0);
        first.same_sweep(&given, &name(first_dir), &format!("--config {}", c.display()))?;
    }
    let cfg = &first.config;
    let plan = &first.plan;
    let points = cfg.sweep_points()?;
    let list = RunList::new(plan, points.len());
    let index = RunIndex::new(plan, &points);
    let present: Vec<PathBuf> = ms.iter().map(|(d, _)| (*d).clone()).collect();
    let locs = locate(&index, &list, &present)?;
    let missing = list.len() - locs.found();
    if missing > 0 {
        let shown: Vec<String> = locs.missing().take(10).map(|p| index.describe(list.get(p))).collect();
        let more = if missing > 10 { format!(" and {} more", missing - 10) } else { String::new() };
        let mut by_shard = String::new();
        if ms.iter().all(|(_, m)| m.shard.count == first.shard.count) && first.shard.count > 1 {
            let n = first.shard.count;
            let mut counts = vec![0usize; n];
            for p in locs.missing() {
                counts[p % n] += 1;
            }
            let parts: Vec<String> = counts
                .iter()
                .enumerate()
                .filter(|(_, c)| **c > 0)
                .map(|(k, c)| format!("shard {}/{n}: {c}", k + 1))
                .collect();
            by_shard = format!(" (missing per shard: {})", parts.join(", "));
        }
        bail!("{missing} of the sweep's {} runs are missing{by_shard}: {}{more}", list.len(), shown.join("; "));
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    };
    if !dirs.iter().any(|d| same(d, &out)) {
        // The merged directory is what one unsharded invocation would have written.
        locs.write_merged(&list, &out, &plan.scenarios)?;
        Manifest::new(cfg, plan, Shard::ALL, list.len(), list.len()).write(&out)?;
        sayln!("merged {} runs from {} director(ies) into {}", locs.found(), dirs.len(), out.join("runs").display());
    }
    report(&out, &points, plan, &list, &locs, true)
}

/// Writes `text` to standard output; a closed pipe ends the output quietly (see [`sayln`]).
fn say(text: &str) -> Result<()> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    match o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing to standard output"),
    }
}

#[cfg(test)]
mod tests {
    use super::parse_regions;

    #[test]
    fn region_lists() {
        assert_eq!(parse_regions("1..6").unwrap(), vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(parse_regions("2..=3").unwrap(), vec![2, 3]);
        assert_eq!(parse_regions("1,3,6").unwrap(), vec![1, 3, 6]);
        assert_eq!(parse_regions("4").unwrap(), vec![4]);
        for bad in ["", "0", "a", "3..1", "1,,2", "1..x"] {
            assert!(parse_regions(bad).is_err(), "{bad}");
        }
        assert_eq!(parse_regions("1..1000").unwrap().len(), 1000);
        let e = parse_regions("1..1000000000000").unwrap_err().to_string();
        assert!(e.contains("1000000000000 values, above the limit 1000"), "{e}");
        let e = parse_regions("1001").unwrap_err().to_string();
        assert!(e.contains("ℓ = 1001 is above the limit 1000"), "{e}");
    }
}
