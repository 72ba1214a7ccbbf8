//! Shared by the integration tests: where the real test data lives.

use std::path::{Path, PathBuf};

/// `rel` under ../shared/data (or `$VASTWORLD_DATA`); a clear failure when it is missing.
pub fn data(rel: &str) -> PathBuf {
    let base = std::env::var("VASTWORLD_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let p = base.join(rel);
    assert!(
        p.exists(),
        "test data {} is missing: set VASTWORLD_DATA or provide ../shared/data",
        p.display()
    );
    p
}
