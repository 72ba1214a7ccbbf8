//! obj importer — placeholder until the importer lands (returns an error, never a scene).

use std::path::Path;

use super::{Scene, SceneError};

pub fn load(path: &Path) -> Result<Scene, SceneError> {
    Err(SceneError::invalid(path, "the obj importer is not implemented yet"))
}
