//! `write_figures` on synthetic, paper-like data: every expected PNG is written, decodes, has
//! the expected size, and is not blank (and carries the palette colours it should).
//!
//! Set `COVERAGE_FIGURES_KEEP=<dir>` to write the figures there and keep them (visual check).

use coverage_core::cbf::CbfStats;
use coverage_core::config::Config;
use coverage_core::density::RasterGeom;
use coverage_swarm::fig8::Fig8Data;
use coverage_swarm::figures::{colour, write_figures};
use coverage_swarm::record::{RegionRecord, RobotRecord, RunRecord, Samples, Seeds};
use coverage_swarm::summary::{summarise_scenario, LSummary, MeanVar, ScenarioSummary, Summary};
use std::ops::Range;
use std::path::{Path, PathBuf};

const RADII_HOMO: [f64; 6] = [2.11; 6];
const RADII_HETERO: [f64; 6] = [2.39, 2.19, 1.78, 1.69, 2.11, 2.03];

/// A small deterministic generator (64-bit LCG), so the test needs no rand dependency.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-12), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

fn config() -> Config {
    // Parsed without `validate` (which generates target sets: not needed for the figures).
    serde_norway::from_str(include_str!("../config/paper.yaml")).expect("config/paper.yaml parses")
}

/// 80 distinct grid centres in the 20 × 20 field: uniform, or clustered toward the corners.
fn targets(clustered: bool, seed: u64) -> Vec<[f64; 2]> {
    let mut r = Lcg(seed);
    let mut cells: Vec<(i32, i32)> = Vec::new();
    while cells.len() < 80 {
        let c = if clustered {
            let corner = (r.next() * 4.0) as i32;
            let (cx, cy) = [(3.0, 3.0), (16.0, 3.0), (3.0, 16.0), (16.0, 16.0)][corner as usize];
            ((cx + 2.2 * r.normal()).round() as i32, (cy + 2.2 * r.normal()).round() as i32)
        } else {
            ((r.next() * 20.0) as i32, (r.next() * 20.0) as i32)
        };
        if (0..20).contains(&c.0) && (0..20).contains(&c.1) && !cells.contains(&c) {
            cells.push(c);
        }
    }
    cells.into_iter().map(|(x, y)| [x as f64, y as f64]).collect()
}

fn d2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Plain Lloyd iterations from the first `l` points taken far apart: clusters of indices.
fn kmeans(pts: &[[f64; 2]], l: usize) -> Vec<Vec<usize>> {
    let mut cs = vec![pts[0]];
    while cs.len() < l {
        let far = pts
            .iter()
            .max_by(|a, b| {
                let da = cs.iter().map(|c| d2(**a, *c)).fold(f64::INFINITY, f64::min);
                let db = cs.iter().map(|c| d2(**b, *c)).fold(f64::INFINITY, f64::min);
                da.partial_cmp(&db).unwrap()
            })
            .unwrap();
        cs.push(*far);
    }
    let mut groups = vec![Vec::new(); l];
    for _ in 0..20 {
        groups = vec![Vec::new(); l];
        for (i, p) in pts.iter().enumerate() {
            let j = (0..l).min_by(|a, b| d2(*p, cs[*a]).partial_cmp(&d2(*p, cs[*b])).unwrap()).unwrap();
            groups[j].push(i);
        }
        for (j, g) in groups.iter().enumerate() {
            if !g.is_empty() {
                let n = g.len() as f64;
                cs[j] = [g.iter().map(|&i| pts[i][0]).sum::<f64>() / n, g.iter().map(|&i| pts[i][1]).sum::<f64>() / n];
            }
        }
    }
    groups
}

/// Counter-clockwise convex hull (monotone chain).
fn hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a.partial_cmp(b).unwrap());
    p.dedup();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut h: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = h.len();
        let it: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in it {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

fn area(h: &[[f64; 2]]) -> f64 {
    (0..h.len()).map(|i| h[i][0] * h[(i + 1) % h.len()][1] - h[(i + 1) % h.len()][0] * h[i][1]).sum::<f64>() / 2.0
}

fn inside(h: &[[f64; 2]], q: [f64; 2]) -> bool {
    (0..h.len()).all(|i| {
        let (a, b) = (h[i], h[(i + 1) % h.len()]);
        (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]) >= -1e-9
    })
}

fn regions(targets: &[[f64; 2]], l: usize) -> Vec<RegionRecord> {
    kmeans(targets, l)
        .into_iter()
        .map(|g| {
            let corners: Vec<[f64; 2]> = g
                .iter()
                .flat_map(|&i| {
                    let [x, y] = targets[i];
                    [[x - 0.5, y - 0.5], [x + 0.5, y - 0.5], [x + 0.5, y + 0.5], [x - 0.5, y + 0.5]]
                })
                .collect();
            let h = hull(corners);
            let n = g.len() as f64;
            RegionRecord {
                centroid: [
                    g.iter().map(|&i| targets[i][0]).sum::<f64>() / n,
                    g.iter().map(|&i| targets[i][1]).sum::<f64>() / n,
                ],
                area_m2: area(&h),
                hull: h,
                grids: g,
                robots: Vec::new(),
            }
        })
        .collect()
}

fn record(scenario: &str, targets: &[[f64; 2]], radii: &[f64], l: usize, start: usize) -> RunRecord {
    let mut r = Lcg(1000 + 37 * start as u64 + l as u64);
    let mut region_list = regions(targets, l);
    let bases: Vec<[f64; 2]> = (0..6).map(|_| [r.next() * 20.0 - 0.5, r.next() * 20.0 - 0.5]).collect();
    let robots: Vec<RobotRecord> = bases
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let j = (i + start) % l;
            region_list[j].robots.push(i);
            let dist = d2(*b, region_list[j].centroid).sqrt();
            let nearest = region_list.iter().map(|g| d2(*b, g.centroid).sqrt()).fold(f64::INFINITY, f64::min);
            RobotRecord {
                id: i,
                base: *b,
                radius_m: radii[i],
                region: j,
                centroid_distance_m: dist,
                deviation_m: dist - nearest,
            }
        })
        .collect();
    let occupancy = region_list
        .iter()
        .map(|g| {
            (g.robots.iter().map(|&i| std::f64::consts::PI * radii[i] * radii[i]).sum::<f64>() / g.area_m2).min(1.0)
        })
        .collect();
    let steady = 0.45 + 0.2 / l as f64;
    let t_s: Vec<f64> = (0..=1200).map(|k| k as f64 * 0.1).collect();
    let phase = r.next() * 6.0;
    let zeta: Vec<f64> =
        t_s.iter().map(|t| steady + (1.0 - steady) * (-t / 8.0).exp() + 0.02 * (t / 3.0 + phase).sin()).collect();
    RunRecord {
        scenario: scenario.into(),
        regions: l,
        start,
        sweep: Default::default(),
        seeds: Seeds { targets: 1, kmeans: 1, maco: 7, bases: 2024 },
        dt_s: 0.02,
        duration_s: 120.0,
        targets: targets.to_vec(),
        region_list,
        robots,
        efficiency_maco: 1.0,
        efficiency_optimum: Some(1.0),
        occupancy,
        samples: Samples { t_s, zeta, zeta_regions: Vec::new(), x: Vec::new(), y: Vec::new() },
        travel_m: (0..6).map(|i| 70.0 - 4.0 * l as f64 + 3.0 * i as f64 + 4.0 * r.normal()).collect(),
        min_distance_m: 0.4,
        qp: vec![CbfStats::default(); 6],
        engine: "headless".into(),
        wall_time_s: 1.0,
    }
}

fn runs() -> Vec<(String, Vec<RunRecord>)> {
    let (tu, tc) = (targets(false, 11), targets(true, 12));
    [
        ("uniform-homogeneous", &tu, &RADII_HOMO),
        ("clustered-homogeneous", &tc, &RADII_HOMO),
        ("clustered-heterogeneous", &tc, &RADII_HETERO),
    ]
    .into_iter()
    .map(|(name, t, radii)| {
        let recs =
            (1..=6).flat_map(|l| (0..4).map(move |s| (l, s))).map(|(l, s)| record(name, t, radii, l, s)).collect();
        (name.to_string(), recs)
    })
    .collect()
}

/// A Fig. 8-like example: robots fly from their bases to their region and circle in it, the
/// density is the floor plus a bump per targeted grid, depleted along the paths so far.
fn fig8(rec: &RunRecord) -> Fig8Data {
    let res = 0.1;
    let trajectories: Vec<Vec<[f64; 2]>> = rec
        .robots
        .iter()
        .map(|rb| {
            let c = rec.region_list[rb.region].centroid;
            (0..=450)
                .map(|k| {
                    let t = k as f64 * 0.1;
                    let s = (t / 8.0).min(1.0);
                    let a = t * 0.4 + rb.id as f64;
                    let orbit = [c[0] + 2.0 * a.cos(), c[1] + 2.0 * a.sin()];
                    [rb.base[0] + (orbit[0] - rb.base[0]) * s, rb.base[1] + (orbit[1] - rb.base[1]) * s]
                })
                .collect()
        })
        .collect();
    let geoms: Vec<RasterGeom> = rec
        .region_list
        .iter()
        .map(|g| {
            let lo = g.hull.iter().fold([f64::INFINITY; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
            let hi = g.hull.iter().fold([f64::NEG_INFINITY; 2], |m, p| [m[0].max(p[0]), m[1].max(p[1])]);
            RasterGeom {
                origin: lo,
                res,
                nx: ((hi[0] - lo[0]) / res).round() as i32,
                ny: ((hi[1] - lo[1]) / res).round() as i32,
            }
        })
        .collect();
    let snapshots = [0.0, 15.0, 30.0, 45.0]
        .iter()
        .map(|&t| {
            let k = (t / 0.1) as usize;
            let maps = rec
                .region_list
                .iter()
                .zip(&geoms)
                .map(|(g, geo)| {
                    let mut v = Vec::with_capacity((geo.nx * geo.ny) as usize);
                    for iy in 0..geo.ny {
                        for ix in 0..geo.nx {
                            let q = [geo.cx(ix), geo.origin[1] + (iy as f64 + 0.5) * res];
                            if !inside(&g.hull, q) {
                                v.push(0.0);
                                continue;
                            }
                            let model = 0.3
                                + 0.433
                                    * g.grids
                                        .iter()
                                        .map(|&i| (-d2(q, rec.targets[i]) / 0.5).exp())
                                        .sum::<f64>()
                                        .min(1.6);
                            let near = trajectories
                                .iter()
                                .flat_map(|tr| tr[..=k].iter().step_by(5))
                                .map(|p| d2(q, *p))
                                .fold(f64::INFINITY, f64::min);
                            v.push((model * (1.0 - 0.85 * (-near / 4.0).exp())).min(1.0));
                        }
                    }
                    v
                })
                .collect();
            (t, maps)
        })
        .collect();
    Fig8Data {
        scenario: rec.scenario.clone(),
        regions: rec.regions,
        field_min: [-0.5, -0.5],
        field_max: [19.5, 19.5],
        grid_size_m: 1.0,
        targets: rec.targets.clone(),
        hulls: rec.region_list.iter().map(|g| g.hull.clone()).collect(),
        centroids: rec.region_list.iter().map(|g| g.centroid).collect(),
        geoms,
        snapshots,
        trajectories,
        radii: rec.robots.iter().map(|r| r.radius_m).collect(),
        robot_region: rec.robots.iter().map(|r| r.region).collect(),
    }
}

fn out_dir(tag: &str) -> (PathBuf, bool) {
    match std::env::var_os("COVERAGE_FIGURES_KEEP") {
        Some(d) => (PathBuf::from(d), true),
        None => {
            let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
            (std::env::temp_dir().join(format!("coverage-figures-{tag}-{}-{nanos}", std::process::id())), false)
        }
    }
}

/// Decoded RGB pixels of a PNG (after checking its signature).
struct Image {
    w: u32,
    h: u32,
    rgb: Vec<[u8; 3]>,
}

fn decode(path: &Path) -> Image {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}: not a PNG signature", path.display());
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let ch = info.color_type.samples();
    assert!(ch >= 3, "{}: expected colour, got {:?}", path.display(), info.color_type);
    let rgb = buf[..info.buffer_size()].chunks(ch).map(|p| [p[0], p[1], p[2]]).collect();
    Image { w: info.width, h: info.height, rgb }
}

impl Image {
    fn non_white_fraction(&self) -> f64 {
        self.rgb.iter().filter(|p| p.iter().any(|c| *c < 245)).count() as f64 / self.rgb.len() as f64
    }
    /// Bounding box (x0, x1, y0, y1) of the pixels of exactly colour `c` in `rows`.
    fn bbox(&self, c: plotters::style::RGBColor, rows: Range<u32>) -> Option<(u32, u32, u32, u32)> {
        let mut b: Option<(u32, u32, u32, u32)> = None;
        for y in rows {
            for x in 0..self.w {
                if self.rgb[(y * self.w + x) as usize] == [c.0, c.1, c.2] {
                    let (x0, x1, y0, y1) = b.unwrap_or((x, x, y, y));
                    b = Some((x0.min(x), x1.max(x), y0.min(y), y1.max(y)));
                }
            }
        }
        b
    }
    /// Pixels of exactly colour `c` in rows `y0..`.
    fn count_below(&self, c: plotters::style::RGBColor, y0: u32) -> usize {
        self.rgb[(y0 * self.w) as usize..].iter().filter(|p| **p == [c.0, c.1, c.2]).count()
    }
}

#[test]
fn writes_every_figure_as_a_non_blank_png_of_the_expected_size() {
    let cfg = config();
    let runs = runs();
    let summary = Summary {
        runs: runs.iter().map(|(_, r)| r.len()).sum(),
        scenarios: runs.iter().map(|(n, r)| summarise_scenario(n, r, None)).collect(),
    };
    let example = runs[2].1.iter().find(|r| r.regions == 3).unwrap();
    let f8 = fig8(example);
    let (dir, keep) = out_dir("all");
    let t0 = std::time::Instant::now();
    let files = write_figures(&cfg, &summary, &runs, Some(&f8), &dir).expect("write_figures");
    let took = t0.elapsed();

    // (name, width, height, header height, palette colours that must appear below the header,
    // minimum non-white fraction)
    type Expected = (&'static str, u32, u32, u32, Vec<usize>, f64);
    let robots: Vec<usize> = (0..6).collect();
    let expected: Vec<Expected> = vec![
        ("fig5_regions_uniform-homogeneous.png", 1500, 1076, 76, robots.clone(), 0.3),
        ("fig5_regions_clustered-homogeneous.png", 1500, 1076, 76, robots.clone(), 0.3),
        ("fig6_occupancy.png", 1620, 496, 76, robots.clone(), 0.03),
        ("fig7_distances.png", 1620, 952, 76, robots.clone(), 0.05),
        ("fig8_density_clustered-heterogeneous.png", 1230, 1226, 106, robots.clone(), 0.3),
        ("fig9_coverage.png", 1620, 532, 76, vec![0, 1, 2], 0.03),
        ("fig10_travel.png", 1620, 558, 76, robots, 0.05),
    ];
    let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    let mut want: Vec<String> = expected.iter().map(|e| e.0.to_string()).collect();
    let mut got = names.clone();
    want.sort();
    got.sort();
    assert_eq!(got, want, "files returned by write_figures");

    for (name, w, h, head, colours, min_ink) in &expected {
        let path = dir.join(name);
        assert!(files.contains(&path), "{name} not in the returned list");
        let img = decode(&path);
        assert_eq!((img.w, img.h), (*w, *h), "{name}: dimensions");
        let ink = img.non_white_fraction();
        let counts: Vec<usize> = colours.iter().map(|&k| img.count_below(colour(k), *head)).collect();
        eprintln!("{name}: {:.1}% non-white, palette pixels below the legend {counts:?}", 100.0 * ink);
        assert!(ink > *min_ink, "{name}: only {:.1}% non-white pixels", 100.0 * ink);
        assert!(ink < 0.97, "{name}: {:.1}% non-white pixels: not a white-background figure", 100.0 * ink);
        for (&k, &n) in colours.iter().zip(&counts) {
            assert!(n >= 100, "{name}: colour {} ({:?}) has only {n} pixels below the legend", k + 1, colour(k));
        }
    }
    // Fig. 6 at ℓ ≤ 6 has six regions; a seventh colour must not appear in its markers.
    let fig6 = decode(&dir.join("fig6_occupancy.png"));
    assert!(fig6.count_below(colour(6), 0) < 30, "fig6 draws a 7th region colour");
    assert!(took.as_secs_f64() < 30.0, "figures took {took:?}");
    if keep {
        eprintln!("figures kept in {} ({took:?})", dir.display());
    } else {
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn nothing_to_draw_writes_nothing_but_creates_the_directory() {
    let (dir, keep) = out_dir("empty");
    let dir = if keep { dir.join("empty") } else { dir };
    let files = write_figures(&config(), &Summary { runs: 0, scenarios: Vec::new() }, &[], None, &dir).unwrap();
    assert!(files.is_empty(), "{files:?}");
    assert!(dir.is_dir());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// One scenario at ℓ = 1 with three robots whose travel, distance and deviation all have mean
/// 50 m and variances 1, 4 and 16 m² (standard deviations 1, 2 and 4 m).
fn spread_summary() -> Summary {
    let stats =
        vec![MeanVar { mean: 50.0, var: 1.0 }, MeanVar { mean: 50.0, var: 4.0 }, MeanVar { mean: 50.0, var: 16.0 }];
    let l = LSummary {
        regions: 1,
        starts: 4,
        areas_m2: vec![300.0],
        total_area_m2: 300.0,
        occupancy: vec![MeanVar { mean: 0.5, var: 0.01 }],
        centroid_distance_m: stats.clone(),
        deviation_m: stats.clone(),
        travel_m: stats,
        zeta_t_s: vec![0.0, 60.0, 120.0],
        zeta_mean: vec![1.0, 0.5, 0.4],
        zeta_var: vec![0.0, 0.01, 0.01],
        zeta_steady: MeanVar { mean: 0.45, var: 0.001 },
        optimum_gap: None,
        min_distance_m: 1.0,
        qp_calls: 0,
        qp_solved: 0,
        qp_fallbacks: 0,
    };
    Summary {
        runs: 4,
        scenarios: vec![ScenarioSummary { name: "s".into(), paper_table3_totals: None, per_l: vec![l] }],
    }
}

/// Checks the three robots' bars in `rows` of `img`: side by side at distinct x (the per-robot
/// spread), and with heights growing linearly in the standard deviation. A bar of length
/// 2·sd·scale + constant gives (h₂ − h₁)/(h₃ − h₂) = (2 − 1)/(4 − 2) = 0.5; bars of ± variance
/// would give (4 − 1)/(16 − 4) = 0.25.
fn assert_sd_bars(name: &str, img: &Image, rows: Range<u32>) {
    let boxes: Vec<(u32, u32, u32, u32)> = (0..3)
        .map(|k| img.bbox(colour(k), rows.clone()).unwrap_or_else(|| panic!("{name}: no bar of robot {}", k + 1)))
        .collect();
    eprintln!("{name}, rows {rows:?}: bars (x0, x1, y0, y1) {boxes:?}");
    let centre = |b: &(u32, u32, u32, u32)| (b.0 + b.1) as f64 / 2.0;
    for k in 1..3 {
        assert!(centre(&boxes[k]) - centre(&boxes[k - 1]) >= 10.0, "{name}: robots' bars not side by side: {boxes:?}");
    }
    let h: Vec<f64> = boxes.iter().map(|b| (b.3 - b.2) as f64).collect();
    let ratio = (h[1] - h[0]) / (h[2] - h[1]);
    assert!(
        (0.4..0.6).contains(&ratio),
        "{name}: bar heights {h:?} give {ratio:.3}, not 0.5 (± sd); 0.25 is ± variance"
    );
    // The means are all 50 m: the bars share their centre row.
    let mid: Vec<f64> = boxes.iter().map(|b| (b.2 + b.3) as f64 / 2.0).collect();
    assert!(mid.iter().all(|m| (m - mid[0]).abs() <= 2.0), "{name}: bar centres {mid:?} differ");
}

#[test]
fn figs_7_and_10_draw_standard_deviations_and_say_so() {
    let (dir, keep) = out_dir("sd");
    let dir = if keep { dir.join("sd") } else { dir };
    let files = write_figures(&config(), &spread_summary(), &[], None, &dir).expect("write_figures");
    assert_eq!(files.len(), 4, "{files:?}");
    // Header: title strip (44) + one legend row (30) + 2; panels of 420 rows below it.
    let head = 76;
    let fig10 = decode(&dir.join("fig10_travel.png"));
    assert_eq!((fig10.w, fig10.h), (540, 76 + 420 + 62));
    assert_sd_bars("fig10", &fig10, head..head + 420);
    let fig7 = decode(&dir.join("fig7_distances.png"));
    assert_eq!((fig7.w, fig7.h), (540, 76 + 2 * 420 + 36));
    assert_sd_bars("fig7 top", &fig7, head..head + 420);
    assert_sd_bars("fig7 bottom", &fig7, head + 420..head + 840);
    // The caption strips hold text (dark pixels) below the panels.
    for (name, img, rows) in [("fig10", &fig10, 496..558), ("fig7", &fig7, 916..952)] {
        let dark = rows.flat_map(|y| (0..img.w).map(move |x| (x, y))).filter(|&(x, y)| {
            let p = img.rgb[(y * img.w + x) as usize];
            p.iter().all(|c| *c < 100)
        });
        assert!(dark.count() > 200, "{name}: no caption text below the panels");
    }
    if !keep {
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
