//! swarm_sim's run record file.

use crate::error::NodeError;

/// The run record as one JSON line.
pub fn write_record(path: &std::path::Path, record: &coverage_core::record::RunRecord) -> Result<(), NodeError> {
    let mut s = serde_json::to_string(record).map_err(|e| NodeError::Run(format!("record: {e}")))?;
    s.push('\n');
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| NodeError::Run(format!("creating {}: {e}", dir.display())))?;
    }
    std::fs::write(path, s).map_err(|e| NodeError::Run(format!("writing {}: {e}", path.display())))?;
    log::info!("wrote the run record to {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_record_is_one_json_line_in_a_directory_made_for_it() {
        let (config, sc, _) = crate::test_support::paper(3, 0);
        let record = coverage_core::experiment::run_one(&config, &sc, 3, 0, 0.2);
        let dir = std::env::temp_dir().join(format!("swarm-record-{}", std::process::id()));
        let path = dir.join("a/b/run.json");
        write_record(&path, &record).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.ends_with('\n') && text.lines().count() == 1, "{text}");
        assert!(serde_json::from_str::<serde_json::Value>(&text).unwrap().is_object());
        assert_eq!(text.trim_end(), serde_json::to_string(&record).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(write_record(std::path::Path::new("/proc/no/such/run.json"), &record).is_err());
    }
}
