//! PNG figures in the spirit of the paper's Figs 5–10, drawn with plotters' bitmap backend.
//!
//! - `fig5_regions_<scenario>.png`: K-means regions for each ℓ, one file per target set.
//! - `fig6_occupancy.png`: φ^j per region vs ℓ, one panel per scenario.
//! - `fig7_distances.png`: ‖p_ib − c^j‖ and its deviation from the nearest centroid per robot.
//! - `fig8_density_<scenario>.png`: density maps and trajectories at t = 0, 15, 30, 45 s.
//! - `fig9_coverage.png`: ζ(t) for ℓ ∈ {1, 3, 6}.
//! - `fig10_travel.png`: travel distance per robot vs ℓ.
//!
//! Figs 6 and 9 draw mean ± variance over the starts, as the paper's captions say (φ and ζ are
//! ratios, so the variance stays small). Figs 7 and 10 draw mean ± standard deviation: the paper's
//! captions read "variance" there too, but a variance is in m² and cannot be read on a metre axis
//! (its bars reached −1000 m); each figure says so in its caption. Figs 9 and 10 depend on the
//! density raster and state the measured bias of the default raster (docs/raster-resolution.md)
//! beside them. Colours follow matplotlib's
//! tab10 cycle (region/robot 1..6: blue, orange, green, red, purple, brown); density maps use
//! viridis on φ ∈ [0, 1]. Text needs DejaVu Sans (Debian package `fonts-dejavu-core`), which is
//! read at run time from [`FONT_PATH`].

use crate::fig8::Fig8Data;
use crate::raster_bias::raster_note;
use crate::record::RunRecord;
use crate::summary::{MeanVar, ScenarioSummary, Summary};
use anyhow::{Context, Result};
use coverage_core::config::Config;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The TTF registered as plotters' "sans-serif".
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
const FONT_PACKAGE: &str = "fonts-dejavu-core";

/// matplotlib's tab10: the paper's colours for regions and robots 1..6 (then cycled).
pub const TAB10: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// viridis at 0, 1/8, …, 1.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (0x44, 0x01, 0x54),
    (0x47, 0x2d, 0x7b),
    (0x3b, 0x52, 0x8b),
    (0x2c, 0x72, 0x8e),
    (0x21, 0x91, 0x8c),
    (0x28, 0xae, 0x80),
    (0x5e, 0xc9, 0x62),
    (0xad, 0xdc, 0x30),
    (0xfd, 0xe7, 0x25),
];

/// Fig. 9's ℓ values (those present; all present ℓ if none is).
const FIG9_LS: [usize; 3] = [1, 3, 6];

const FONT: &str = "sans-serif";
/// Height of a figure's title strip, and of each legend row below it.
const TITLE_H: u32 = 44;
const LEGEND_ROW_H: u32 = 30;
const PANEL_W: u32 = 540;
const PANEL_H: u32 = 420;
/// Height of each caption line in a figure's bottom strip.
const FOOTER_ROW_H: u32 = 26;

/// The caption line of Figs 7 and 10 about their bars.
pub const SD_NOTE: &str = "Bars: mean ± standard deviation over the starts. The paper's caption reads \"variance\"; \
     a variance (m²) cannot be read on this metre axis.";

pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Colour of region / robot `k` (0-based).
pub fn colour(k: usize) -> RGBColor {
    TAB10[k % TAB10.len()]
}

/// viridis colour of `v` (clamped to [0, 1]).
pub fn viridis(v: f64) -> RGBColor {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let s = v * (VIRIDIS.len() - 1) as f64;
    let i = (s.floor() as usize).min(VIRIDIS.len() - 2);
    let f = s - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The figure font is missing or unusable. Clone (the I/O error shared), so that the one
/// attempt per process answers every later call the same.
#[derive(Debug, Clone, thiserror::Error)]
pub enum FontError {
    #[error("cannot read the figure font {path} ({error}); install the Debian package {FONT_PACKAGE}")]
    Unreadable { path: &'static str, error: Arc<std::io::Error> },
    #[error("{path} is not a usable TrueType font (package {FONT_PACKAGE})")]
    NotTrueType { path: &'static str },
}

/// Reads a TTF for plotters (leaked: it is read once per process and lives to its end).
fn read_font(path: &'static str) -> std::result::Result<&'static [u8], FontError> {
    let bytes = std::fs::read(path).map_err(|e| FontError::Unreadable { path, error: Arc::new(e) })?;
    Ok(Box::leak(bytes.into_boxed_slice()))
}

/// Registers DejaVu Sans as "sans-serif" once; a clear error if the font is not installed.
pub(crate) fn ensure_font() -> std::result::Result<(), FontError> {
    static FONT_READY: OnceLock<std::result::Result<(), FontError>> = OnceLock::new();
    FONT_READY
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, read_font(FONT_PATH)?)
                .map_err(|_| FontError::NotTrueType { path: FONT_PATH })
        })
        .clone()
}

/// Writes every figure into `dir`, returning the files written.
pub fn write_figures(
    config: &Config,
    summary: &Summary,
    runs: &[(String, Vec<RunRecord>)],
    fig8: Option<&Fig8Data>,
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    ensure_font()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = Vec::new();
    let mut out = |name: String, draw: &dyn Fn(&Path) -> Result<()>| -> Result<()> {
        let path = dir.join(name);
        draw(&path).with_context(|| format!("drawing {}", path.display()))?;
        files.push(path);
        Ok(())
    };

    for (scenario, by_l) in fig5_sources(config, runs) {
        out(format!("fig5_regions_{}.png", file_stem(scenario)), &|p| fig5(p, config, scenario, &by_l))?;
    }
    let sc = &summary.scenarios;
    if !sc.is_empty() {
        out("fig6_occupancy.png".into(), &|p| fig6(p, sc))?;
        out("fig7_distances.png".into(), &|p| fig7(p, sc))?;
    }
    let res = config.density.resolution_m;
    if let Some(f8) = fig8 {
        let interval = config.simulation.record_every() as f64 * config.simulation.dt_s;
        out(format!("fig8_density_{}.png", file_stem(&f8.scenario)), &|p| fig8_png(p, f8, interval))?;
    }
    if !sc.is_empty() {
        out("fig9_coverage.png".into(), &|p| fig9(p, sc, &raster_note(res, true)))?;
        out("fig10_travel.png".into(), &|p| fig10(p, sc, &raster_note(res, false)))?;
    }
    Ok(files)
}

/// A scenario name made safe for a file name.
fn file_stem(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// "(a) name", "(b) name", … as the paper labels its sub-figures.
fn panel_label(k: usize, name: &str) -> String {
    let letter = (b'a' + (k % 26) as u8) as char;
    format!("({letter}) {name}")
}

pub(crate) fn font(size: f64) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}

/// Height of the title + legend strip for `items` legend entries, `per_row` to a row.
pub(crate) fn header_h(items: usize, per_row: usize) -> u32 {
    TITLE_H + LEGEND_ROW_H * items.div_ceil(per_row.max(1)).max(1) as u32 + 2
}

/// Draws a figure title and a legend (filled dots + labels, `per_row` to a centred row) into
/// the top strip of `root`, returning the area below it.
pub(crate) fn header<'a>(
    root: &Area<'a>,
    title: &str,
    legend: &[(String, RGBColor)],
    per_row: usize,
) -> Result<Area<'a>> {
    let (top, body) = root.split_vertically(header_h(legend.len(), per_row));
    let (w, _) = top.dim_in_pixel();
    let title_style = font(24.0).pos(Pos::new(HPos::Center, VPos::Center));
    top.draw(&Text::new(title.to_string(), (w as i32 / 2, TITLE_H as i32 / 2), title_style))?;
    let style = font(17.0).pos(Pos::new(HPos::Left, VPos::Center));
    let (dot, gap, sep) = (7, 8, 26);
    for (row, items) in legend.chunks(per_row.max(1)).enumerate() {
        let widths: Vec<i32> = items
            .iter()
            .map(|(s, _)| top.estimate_text_size(s, &style).map(|(tw, _)| 2 * dot + gap + tw as i32))
            .collect::<std::result::Result<_, _>>()?;
        let total: i32 = widths.iter().sum::<i32>() + sep * (widths.len() as i32 - 1);
        let y = (TITLE_H + LEGEND_ROW_H * row as u32 + LEGEND_ROW_H / 2) as i32;
        let mut x = (w as i32 - total) / 2;
        for ((label, c), lw) in items.iter().zip(&widths) {
            top.draw(&Circle::new((x + dot, y), dot, c.filled()))?;
            top.draw(&Text::new(label.clone(), (x + 2 * dot + gap, y), style.clone()))?;
            x += lw + sep;
        }
    }
    Ok(body)
}

/// Height of a bottom caption strip of `lines` lines.
pub(crate) fn footer_h(lines: usize) -> u32 {
    FOOTER_ROW_H * lines as u32 + 10
}

/// Draws caption lines (left-aligned) into the bottom strip of `root`, returning the area above.
pub(crate) fn footer<'a>(root: &Area<'a>, lines: &[&str]) -> Result<Area<'a>> {
    let (_, h) = root.dim_in_pixel();
    let (body, bottom) = root.split_vertically(h - footer_h(lines.len()));
    let style = font(16.0).pos(Pos::new(HPos::Left, VPos::Center));
    for (k, line) in lines.iter().enumerate() {
        let y = (FOOTER_ROW_H * k as u32 + FOOTER_ROW_H / 2) as i32;
        bottom.draw(&Text::new(line.to_string(), (18, y), style.clone()))?;
    }
    Ok(body)
}

/// Tick labels with a number of decimals suited to the axis span.
fn ticks(span: f64) -> impl Fn(&f64) -> String {
    let decimals = if span >= 10.0 {
        0
    } else if span >= 1.0 {
        1
    } else {
        2
    };
    move |v: &f64| {
        let v = if v.abs() < 1e-12 { 0.0 } else { *v };
        format!("{v:.decimals$}")
    }
}

/// ℓ as an integer tick label (blank between integers).
fn int_label(x: &f64) -> String {
    if (x - x.round()).abs() < 1e-6 {
        format!("{:.0}", x)
    } else {
        String::new()
    }
}

// ---------------------------------------------------------------------------------------
// Fig. 5: regions from K-means

/// One scenario per distinct target set, with the first record of each ℓ (sorted by ℓ).
fn fig5_sources<'r>(config: &Config, runs: &'r [(String, Vec<RunRecord>)]) -> Vec<(&'r str, Vec<&'r RunRecord>)> {
    let mut seen: Vec<String> = Vec::new();
    let mut out = Vec::new();
    for (name, recs) in runs {
        let set = config.scenario(name).map_or_else(|| name.clone(), |s| s.targets.clone());
        if seen.contains(&set) || recs.is_empty() {
            continue;
        }
        seen.push(set);
        let mut ls: Vec<usize> = recs.iter().map(|r| r.regions).collect();
        ls.sort_unstable();
        ls.dedup();
        let by_l = ls.iter().filter_map(|&l| recs.iter().find(|r| r.regions == l)).collect();
        out.push((name.as_str(), by_l));
    }
    out
}

/// Builds a chart over `x` × `y` whose plotting area has equal scales on both axes (the
/// shorter data range is widened symmetrically to fill the area).
/// An equal-aspect chart of the field in metres with labelled x/y axes and no mesh (Figs 5 and 8).
fn field_chart<'a, 'b>(area: &'a Area<'b>, min: [f64; 2], max: [f64; 2]) -> Result<Chart<'a, 'b>> {
    let mut chart = equal_aspect_chart(area, min[0]..max[0], min[1]..max[1], 40, 48)?;
    let fmt = ticks(max[0] - min[0]);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(font(14.0))
        .axis_desc_style(font(15.0))
        .draw()?;
    Ok(chart)
}

fn equal_aspect_chart<'a, 'b>(
    area: &'a Area<'b>,
    x: Range<f64>,
    y: Range<f64>,
    x_label: u32,
    y_label: u32,
) -> Result<Chart<'a, 'b>> {
    let probe = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(x_label)
        .y_label_area_size(y_label)
        .build_cartesian_2d(x.clone(), y.clone())?;
    let (pw, ph) = probe.plotting_area().dim_in_pixel();
    drop(probe);
    let (dx, dy) = (x.end - x.start, y.end - y.start);
    let (pw, ph) = (pw.max(1) as f64, ph.max(1) as f64);
    let (x, y) = if dx / dy < pw / ph {
        let grow = (dy * pw / ph - dx) / 2.0;
        (x.start - grow..x.end + grow, y)
    } else {
        let grow = (dx * ph / pw - dy) / 2.0;
        (x, y.start - grow..y.end + grow)
    };
    Ok(ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(x_label)
        .y_label_area_size(y_label)
        .build_cartesian_2d(x, y)?)
}

fn fig5(path: &Path, config: &Config, scenario: &str, by_l: &[&RunRecord]) -> Result<()> {
    let n = by_l.len().max(1);
    let cols = n.min(3);
    let rows = n.div_ceil(cols);
    let (pw, ph) = (500u32, 500u32);
    let lmax = by_l.iter().map(|r| r.regions).max().unwrap_or(0);
    let legend: Vec<(String, RGBColor)> = (0..lmax).map(|j| (format!("region {}", j + 1), colour(j))).collect();
    let root =
        BitMapBackend::new(path, (pw * cols as u32, ph * rows as u32 + header_h(legend.len(), 10))).into_drawing_area();
    root.fill(&WHITE)?;
    let body = header(&root, &format!("Fig. 5: K-means regions, {scenario}"), &legend, 10)?;
    let field = &config.field;
    let ds = field.grid_size_m;
    for (rec, area) in by_l.iter().zip(body.split_evenly((rows, cols))) {
        let area = area.titled(&format!("ℓ = {}", rec.regions), font(20.0))?;
        let mut chart = field_chart(&area, field.min_m, field.max_m)?;
        // The field's grid lines and border.
        let (lo, hi) = ((field.min_m[0], field.min_m[1]), (field.max_m[0], field.max_m[1]));
        let grid = RGBColor(228, 228, 228);
        let (nx, ny) = (((hi.0 - lo.0) / ds).round() as usize, ((hi.1 - lo.1) / ds).round() as usize);
        chart.draw_series((0..=nx).map(|k| {
            let x = lo.0 + k as f64 * ds;
            PathElement::new(vec![(x, lo.1), (x, hi.1)], grid.stroke_width(1))
        }))?;
        chart.draw_series((0..=ny).map(|k| {
            let y = lo.1 + k as f64 * ds;
            PathElement::new(vec![(lo.0, y), (hi.0, y)], grid.stroke_width(1))
        }))?;
        chart.draw_series(std::iter::once(Rectangle::new([lo, hi], BLACK.stroke_width(1))))?;
        // Targeted grids: light grey squares (in their region's tint when allocated).
        let mut region_of = vec![None; rec.targets.len()];
        for (j, reg) in rec.region_list.iter().enumerate() {
            for &g in &reg.grids {
                if let Some(slot) = region_of.get_mut(g) {
                    *slot = Some(j);
                }
            }
        }
        chart.draw_series(rec.targets.iter().zip(&region_of).map(|(h, j)| {
            let fill = match j {
                Some(j) => colour(*j).mix(0.25),
                None => RGBColor(170, 170, 170).mix(0.6),
            };
            Rectangle::new([(h[0] - ds / 2.0, h[1] - ds / 2.0), (h[0] + ds / 2.0, h[1] + ds / 2.0)], fill.filled())
        }))?;
        chart.draw_series(rec.targets.iter().map(|h| {
            Rectangle::new(
                [(h[0] - ds / 2.0, h[1] - ds / 2.0), (h[0] + ds / 2.0, h[1] + ds / 2.0)],
                RGBColor(90, 90, 90).stroke_width(1),
            )
        }))?;
        // Hulls: translucent fill plus a solid outline, then the centroids.
        for (j, reg) in rec.region_list.iter().enumerate() {
            let c = colour(j);
            let pts: Vec<(f64, f64)> = reg.hull.iter().map(|p| (p[0], p[1])).collect();
            if pts.len() >= 3 {
                chart.draw_series(std::iter::once(Polygon::new(pts.clone(), c.mix(0.30).filled())))?;
            }
            let mut closed = pts;
            if let Some(&first) = closed.first() {
                closed.push(first);
            }
            chart.draw_series(std::iter::once(PathElement::new(closed, c.stroke_width(3))))?;
        }
        for (j, reg) in rec.region_list.iter().enumerate() {
            let p = (reg.centroid[0], reg.centroid[1]);
            chart.draw_series([Circle::new(p, 8, colour(j).filled()), Circle::new(p, 8, BLACK.stroke_width(2))])?;
        }
    }
    root.present()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Figs 6, 7, 10: error bars per ℓ

/// Points of one coloured series: (ℓ, statistic).
type Series = Vec<(usize, MeanVar)>;

/// Half-length of an error bar: the variance (Fig. 6) or the standard deviation (Figs 7, 10).
type Spread = fn(&MeanVar) -> f64;

fn variance(m: &MeanVar) -> f64 {
    m.var
}

fn std_dev(m: &MeanVar) -> f64 {
    m.var.max(0.0).sqrt()
}

/// y range covering every mean ± spread, from 0 (or below, if something is negative).
fn auto_range(series: &[Series], spread: Spread) -> Range<f64> {
    let vals = series.iter().flatten();
    let lo = vals.clone().map(|(_, m)| m.mean - spread(m)).fold(0.0, f64::min);
    let hi = vals.map(|(_, m)| m.mean + spread(m)).fold(f64::NEG_INFINITY, f64::max);
    let hi = if hi.is_finite() && hi > lo { hi } else { lo + 1.0 };
    let pad = 0.06 * (hi - lo);
    (if lo < 0.0 { lo - pad } else { lo })..hi + pad
}

/// One panel of error bars: x = ℓ, one series per region/robot (coloured by index), points
/// spread around each integer ℓ so that the bars do not overlap.
fn errorbar_panel(
    area: &Area,
    caption: &str,
    y_desc: &str,
    series: &[Series],
    spread: Spread,
    y: Range<f64>,
) -> Result<()> {
    let lmax = series.iter().flatten().map(|(l, _)| *l).max().unwrap_or(1).max(1);
    let fmt = ticks(y.end - y.start);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, font(19.0))
        .margin(10)
        .margin_right(18)
        .x_label_area_size(40)
        .y_label_area_size(58)
        .build_cartesian_2d(0.5..lmax as f64 + 0.5, y)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .max_light_lines(1)
        .light_line_style(RGBColor(242, 242, 242))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_labels(lmax * 2 + 2)
        .x_label_formatter(&int_label)
        .y_label_formatter(&fmt)
        .x_desc("ℓ (number of regions)")
        .y_desc(y_desc)
        .label_style(font(14.0))
        .axis_desc_style(font(15.0))
        .draw()?;
    let offsets = 0.7;
    for l in 1..=lmax {
        let present: Vec<usize> = (0..series.len()).filter(|&k| series[k].iter().any(|(sl, _)| *sl == l)).collect();
        let m = present.len();
        for (pos, &k) in present.iter().enumerate() {
            let step = if m > 1 { offsets / m as f64 } else { 0.0 };
            let x = l as f64 + (pos as f64 - (m as f64 - 1.0) / 2.0) * step;
            for (_, mv) in series[k].iter().filter(|(sl, _)| *sl == l) {
                let c = colour(k);
                let half = spread(mv);
                chart.draw_series(std::iter::once(ErrorBar::new_vertical(
                    x,
                    mv.mean - half,
                    mv.mean,
                    mv.mean + half,
                    c.filled().stroke_width(2),
                    10,
                )))?;
            }
        }
    }
    Ok(())
}

/// The per-region (φ^j) or per-robot series of a scenario.
fn collect(sc: &ScenarioSummary, f: impl Fn(&crate::summary::LSummary) -> &Vec<MeanVar>) -> Vec<Series> {
    let n = sc.per_l.iter().map(|l| f(l).len()).max().unwrap_or(0);
    (0..n).map(|k| sc.per_l.iter().filter_map(|l| f(l).get(k).map(|mv| (l.regions, *mv))).collect()).collect()
}

fn robots_legend(scs: &[ScenarioSummary]) -> Vec<(String, RGBColor)> {
    let n = scs.iter().flat_map(|s| s.per_l.iter()).map(|l| l.travel_m.len()).max().unwrap_or(0);
    (0..n).map(|i| (format!("robot {}", i + 1), colour(i))).collect()
}

fn fig6(path: &Path, scs: &[ScenarioSummary]) -> Result<()> {
    let n = scs.len();
    let lmax = scs.iter().flat_map(|s| s.per_l.iter()).map(|l| l.occupancy.len()).max().unwrap_or(0);
    let legend: Vec<_> = (0..lmax).map(|j| (format!("region {}", j + 1), colour(j))).collect();
    let root = BitMapBackend::new(path, (PANEL_W * n as u32, PANEL_H + header_h(legend.len(), 10))).into_drawing_area();
    root.fill(&WHITE)?;
    let body = header(&root, "Fig. 6: occupancy ratio φ^j (mean ± variance)", &legend, 10)?;
    for (k, (sc, area)) in scs.iter().zip(body.split_evenly((1, n))).enumerate() {
        let series = collect(sc, |l| &l.occupancy);
        errorbar_panel(&area, &panel_label(k, &sc.name), "φ^j", &series, variance, 0.0..1.05)?;
    }
    root.present()?;
    Ok(())
}

fn fig7(path: &Path, scs: &[ScenarioSummary]) -> Result<()> {
    let n = scs.len();
    let legend = robots_legend(scs);
    let size = (PANEL_W * n as u32, 2 * PANEL_H + header_h(legend.len(), 10) + footer_h(1));
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let main = footer(&root, &[SD_NOTE])?;
    let body = header(
        &main,
        "Fig. 7: distance to the allocated centroid (top) and deviation from the nearest (bottom), mean ± SD",
        &legend,
        10,
    )?;
    let panels = body.split_evenly((2, n));
    for (k, sc) in scs.iter().enumerate() {
        let dist = collect(sc, |l| &l.centroid_distance_m);
        let dev = collect(sc, |l| &l.deviation_m);
        let (top, bottom) = (&panels[k], &panels[n + k]);
        errorbar_panel(top, &panel_label(k, &sc.name), "‖p_ib − c^j‖ (m)", &dist, std_dev, auto_range(&dist, std_dev))?;
        errorbar_panel(bottom, &panel_label(k, &sc.name), "deviation (m)", &dev, std_dev, auto_range(&dev, std_dev))?;
    }
    root.present()?;
    Ok(())
}

fn fig10(path: &Path, scs: &[ScenarioSummary], raster: &str) -> Result<()> {
    let n = scs.len();
    let legend = robots_legend(scs);
    let size = (PANEL_W * n as u32, PANEL_H + header_h(legend.len(), 10) + footer_h(2));
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let main = footer(&root, &[SD_NOTE, raster])?;
    let body = header(&main, "Fig. 10: total travel distance per robot (mean ± standard deviation)", &legend, 10)?;
    for (k, (sc, area)) in scs.iter().zip(body.split_evenly((1, n))).enumerate() {
        let series = collect(sc, |l| &l.travel_m);
        let y = auto_range(&series, std_dev);
        errorbar_panel(&area, &panel_label(k, &sc.name), "travel distance (m)", &series, std_dev, y)?;
    }
    root.present()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fig. 9: ζ(t)

/// The ℓ values Fig. 9 shows: {1, 3, 6} ∩ present, or every present ℓ if none of those is.
fn fig9_ls(scs: &[ScenarioSummary]) -> Vec<usize> {
    let mut present: Vec<usize> = scs.iter().flat_map(|s| s.per_l.iter().map(|l| l.regions)).collect();
    present.sort_unstable();
    present.dedup();
    let chosen: Vec<usize> = FIG9_LS.iter().copied().filter(|l| present.contains(l)).collect();
    if chosen.is_empty() {
        present
    } else {
        chosen
    }
}

fn fig9(path: &Path, scs: &[ScenarioSummary], raster: &str) -> Result<()> {
    let n = scs.len();
    let ls = fig9_ls(scs);
    let legend: Vec<_> = ls.iter().enumerate().map(|(k, l)| (format!("ℓ = {l}"), colour(k))).collect();
    let size = (PANEL_W * n as u32, PANEL_H + header_h(legend.len(), 10) + footer_h(1));
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let main = footer(&root, &[raster])?;
    let body = header(&main, "Fig. 9: coverage ratio ζ(t) over H (mean ± variance)", &legend, 10)?;
    for (k, (sc, area)) in scs.iter().zip(body.split_evenly((1, n))).enumerate() {
        let shown: Vec<(usize, &crate::summary::LSummary)> = ls
            .iter()
            .enumerate()
            .filter_map(|(c, l)| sc.per_l.iter().find(|s| s.regions == *l).map(|s| (c, s)))
            .collect();
        let t_end = shown.iter().filter_map(|(_, s)| s.zeta_t_s.last().copied()).fold(0.0, f64::max);
        let t_end = if t_end > 0.0 { t_end } else { 1.0 };
        let y_hi = shown
            .iter()
            .flat_map(|(_, s)| s.zeta_mean.iter().zip(&s.zeta_var).map(|(m, v)| m + v))
            .fold(1.05, f64::max);
        let mut chart = ChartBuilder::on(&area)
            .caption(panel_label(k, &sc.name), font(19.0))
            .margin(10)
            .margin_right(24)
            .x_label_area_size(40)
            .y_label_area_size(58)
            .build_cartesian_2d(0.0..t_end, 0.0..y_hi)?;
        let (fx, fy) = (ticks(t_end), ticks(y_hi));
        chart
            .configure_mesh()
            .max_light_lines(1)
            .light_line_style(RGBColor(242, 242, 242))
            .bold_line_style(RGBColor(215, 215, 215))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_desc("t (s)")
            .y_desc("ζ")
            .label_style(font(14.0))
            .axis_desc_style(font(15.0))
            .draw()?;
        for (c, s) in &shown {
            let col = colour(*c);
            let pts = s.zeta_t_s.iter().zip(s.zeta_mean.iter().zip(&s.zeta_var));
            let mut band: Vec<(f64, f64)> = pts.clone().map(|(t, (m, v))| (*t, m + v)).collect();
            band.extend(pts.clone().rev().map(|(t, (m, v))| (*t, m - v)));
            if band.len() >= 3 {
                chart.draw_series(std::iter::once(Polygon::new(band, col.mix(0.25).filled())))?;
            }
            chart.draw_series(LineSeries::new(pts.map(|(t, (m, _))| (*t, *m)), col.stroke_width(2)))?;
        }
    }
    root.present()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fig. 8: density maps and trajectories

fn fig8_png(path: &Path, f: &Fig8Data, interval_s: f64) -> Result<()> {
    let (pw, ph, bar_w) = (560u32, 560u32, 110u32);
    let legend: Vec<_> = f
        .radii
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let reg = f.robot_region.get(i).map_or(String::new(), |j| format!(", region {}", j + 1));
            (format!("robot {} (R = {r:.2} m{reg})", i + 1), colour(i))
        })
        .collect();
    let root = BitMapBackend::new(path, (2 * pw + bar_w, 2 * ph + header_h(legend.len(), 3))).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!("Fig. 8: density φ and trajectories (dashed; × = base), {}, ℓ = {}", f.scenario, f.regions);
    let body = header(&root, &title, &legend, 3)?;
    let (maps, bar) = body.split_horizontally(2 * pw);
    // The example run snapshots t = 0, 15, 30, 45 s: the first four snapshots, in order.
    for (area, (t, values)) in maps.split_evenly((2, 2)).iter().zip(&f.snapshots) {
        fig8_panel(area, f, *t, values, interval_s)?;
    }
    colour_bar(&bar)?;
    root.present()?;
    Ok(())
}

fn fig8_panel(area: &Area, f: &Fig8Data, t: f64, values: &[Vec<f64>], interval_s: f64) -> Result<()> {
    let area = area.titled(&format!("t = {t:.0} s"), font(20.0))?;
    let mut chart = field_chart(&area, f.field_min, f.field_max)?;
    let (lo, hi) = ((f.field_min[0], f.field_min[1]), (f.field_max[0], f.field_max[1]));
    chart.draw_series(std::iter::once(Rectangle::new([lo, hi], RGBColor(245, 245, 245).filled())))?;
    // Heat map: one rectangle per non-zero raster cell.
    for (g, vals) in f.geoms.iter().zip(values) {
        let nx = g.nx.max(0) as usize;
        chart.draw_series(vals.iter().enumerate().filter(|(_, v)| **v > 0.0).map(|(k, v)| {
            let (ix, iy) = ((k % nx.max(1)) as f64, (k / nx.max(1)) as f64);
            let x0 = g.origin[0] + ix * g.res;
            let y0 = g.origin[1] + iy * g.res;
            Rectangle::new([(x0, y0), (x0 + g.res, y0 + g.res)], viridis(*v).filled())
        }))?;
    }
    chart.draw_series(std::iter::once(Rectangle::new([lo, hi], BLACK.stroke_width(1))))?;
    // Hull outlines in the region's colour.
    for (j, hull) in f.hulls.iter().enumerate() {
        let mut pts: Vec<(f64, f64)> = hull.iter().map(|p| (p[0], p[1])).collect();
        if let Some(&first) = pts.first() {
            pts.push(first);
        }
        chart.draw_series(std::iter::once(PathElement::new(pts, colour(j).stroke_width(3))))?;
    }
    // Trajectories so far (dashed), current position and sensing circle.
    let k_now = if interval_s > 0.0 { (t / interval_s).round() as usize } else { 0 };
    for (i, traj) in f.trajectories.iter().enumerate() {
        if traj.is_empty() {
            continue;
        }
        let c = colour(i);
        let k = k_now.min(traj.len() - 1);
        let so_far: Vec<(f64, f64)> = traj[..=k].iter().map(|p| (p[0], p[1])).collect();
        if so_far.len() >= 2 {
            chart.draw_series(DashedLineSeries::new(so_far.clone(), 6, 4, c.stroke_width(2)))?;
        }
        let p = so_far[so_far.len() - 1];
        let start = so_far[0];
        chart.draw_series(std::iter::once(Cross::new(start, 5, c.stroke_width(2))))?;
        chart.draw_series([Circle::new(p, 6, c.filled()), Circle::new(p, 6, WHITE.stroke_width(2))])?;
        if let Some(&r) = f.radii.get(i) {
            let ring: Vec<(f64, f64)> = (0..=72)
                .map(|s| {
                    let a = s as f64 / 72.0 * std::f64::consts::TAU;
                    (p.0 + r * a.cos(), p.1 + r * a.sin())
                })
                .collect();
            chart.draw_series(std::iter::once(PathElement::new(ring, c.stroke_width(2))))?;
        }
    }
    Ok(())
}

/// A vertical viridis bar for φ ∈ [0, 1], labelled on its right.
fn colour_bar(area: &Area) -> Result<()> {
    let (_, h) = area.dim_in_pixel();
    let (x0, x1) = (14, 40);
    let (top, bottom) = (h as i32 / 6, h as i32 - h as i32 / 6);
    let steps = 200;
    for s in 0..steps {
        let y_hi = bottom - (bottom - top) * (s + 1) / steps;
        let y_lo = bottom - (bottom - top) * s / steps;
        area.draw(&Rectangle::new([(x0, y_hi), (x1, y_lo)], viridis((s as f64 + 0.5) / steps as f64).filled()))?;
    }
    area.draw(&Rectangle::new([(x0, top), (x1, bottom)], BLACK.stroke_width(1)))?;
    let style = font(14.0).pos(Pos::new(HPos::Left, VPos::Center));
    for k in 0..=5 {
        let y = bottom - (bottom - top) * k / 5;
        area.draw(&PathElement::new(vec![(x1, y), (x1 + 5, y)], BLACK.stroke_width(1)))?;
        area.draw(&Text::new(format!("{:.1}", k as f64 / 5.0), (x1 + 8, y), style.clone()))?;
    }
    let title = font(18.0).pos(Pos::new(HPos::Center, VPos::Bottom));
    area.draw(&Text::new("φ".to_string(), ((x0 + x1) / 2, top - 10), title))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_runs_from_dark_purple_to_yellow_and_clamps() {
        assert_eq!(viridis(0.0), RGBColor(0x44, 0x01, 0x54));
        assert_eq!(viridis(1.0), RGBColor(0xfd, 0xe7, 0x25));
        assert_eq!(viridis(0.5), RGBColor(0x21, 0x91, 0x8c));
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        // Brightness (sum of channels) grows along the map.
        let sum = |c: RGBColor| c.0 as u32 + c.1 as u32 + c.2 as u32;
        assert!((1..=20).all(|k| sum(viridis(k as f64 / 20.0)) >= sum(viridis((k - 1) as f64 / 20.0))));
    }

    #[test]
    fn palette_is_tab10_and_cycles() {
        assert_eq!(colour(0), RGBColor(31, 119, 180));
        assert_eq!(colour(5), RGBColor(140, 86, 75));
        assert_eq!(colour(10), colour(0));
    }

    #[test]
    fn tick_labels_follow_the_span() {
        assert_eq!(ticks(120.0)(&40.0), "40");
        assert_eq!(ticks(1.05)(&0.2), "0.2");
        assert_eq!(ticks(0.5)(&0.25), "0.25");
        assert_eq!(ticks(1.0)(&-1e-15), "0.0");
        assert_eq!(int_label(&3.0), "3");
        assert_eq!(int_label(&3.5), "");
    }

    #[test]
    fn a_missing_font_names_the_path_and_the_package() {
        let e = read_font("/nonexistent/DejaVuSans.ttf").unwrap_err().to_string();
        assert!(e.contains("/nonexistent/DejaVuSans.ttf") && e.contains("fonts-dejavu-core"), "{e}");
    }

    fn ls(regions: &[usize]) -> ScenarioSummary {
        let l = |r| crate::summary::LSummary {
            regions: r,
            starts: 1,
            areas_m2: vec![],
            total_area_m2: 0.0,
            occupancy: vec![],
            centroid_distance_m: vec![],
            deviation_m: vec![],
            travel_m: vec![],
            zeta_t_s: vec![],
            zeta_mean: vec![],
            zeta_var: vec![],
            zeta_steady: MeanVar { mean: 0.0, var: 0.0 },
            optimum_gap: None,
            min_distance_m: 0.0,
            qp_calls: 0,
            qp_solved: 0,
            qp_fallbacks: 0,
        };
        ScenarioSummary { name: "s".into(), paper_table3_totals: None, per_l: regions.iter().map(|&r| l(r)).collect() }
    }

    #[test]
    fn fig9_shows_1_3_6_when_present_else_everything() {
        assert_eq!(fig9_ls(&[ls(&[1, 2, 3, 4, 5, 6])]), vec![1, 3, 6]);
        assert_eq!(fig9_ls(&[ls(&[2, 3]), ls(&[6])]), vec![3, 6]);
        assert_eq!(fig9_ls(&[ls(&[2, 4])]), vec![2, 4]);
    }
}
