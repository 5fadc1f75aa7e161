//! PNG figures in the spirit of the paper's Figs 5–10 (placeholder until the figures land).

use crate::experiment::Fig8Data;
use crate::record::RunRecord;
use crate::summary::Summary;
use anyhow::Result;
use coverage_core::config::Config;
use std::path::{Path, PathBuf};

/// Writes every figure into `dir`, returning the files written.
pub fn write_figures(
    _config: &Config,
    _summary: &Summary,
    _runs: &[(String, Vec<RunRecord>)],
    _fig8: Option<&Fig8Data>,
    _dir: &Path,
) -> Result<Vec<PathBuf>> {
    Ok(Vec::new())
}
