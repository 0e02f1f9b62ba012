//! The scene file: JSON under `scenes/`, units in the key names, a format version, unknown
//! fields rejected. This first version holds what `locate` needs (camera, gear, vision,
//! pose); the testbed's platforms, motion and controller settings join it later with the
//! same conventions.

use std::path::{Path, PathBuf};

use controller::camera::Camera;
use controller::gear::GearGeometry;
use controller::pose::PoseConfig;
use controller::vision::VisionConfig;
use serde::{Deserialize, Serialize};

/// The format version this build reads.
pub const FORMAT_VERSION: u32 = 1;

/// A scene file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Must equal [`FORMAT_VERSION`].
    pub format_version: u32,
    /// A short name, for reports.
    #[serde(default)]
    pub name: String,
    /// What the scene reproduces (free text).
    #[serde(default)]
    pub description: String,
    /// The navigation camera.
    pub camera: Camera,
    /// The landing gear.
    pub gear: GearGeometry,
    /// Vision settings.
    #[serde(default)]
    pub vision: VisionConfig,
    /// Pose settings.
    #[serde(default)]
    pub pose: PoseConfig,
}

/// A scene that could not be read; the message names the file, the field and the reason.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: cannot read the scene file: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The JSON is malformed or a field is missing, unknown or of the wrong type.
    #[error("{path}: at `{field}`: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The field's path (`.` for the whole document).
        field: String,
        /// Why.
        reason: String,
    },
    /// A value is out of range.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The controller's validation error, naming the field.
        source: controller::Error,
    },
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates scene JSON; `path` only labels errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SceneError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let scene: Scene = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = e.path().to_string();
            SceneError::Parse {
                path: path.to_owned(),
                field,
                reason: e.into_inner().to_string(),
            }
        })?;
        scene.validate().map_err(|source| SceneError::Invalid {
            path: path.to_owned(),
            source,
        })?;
        Ok(scene)
    }

    /// Checks every section.
    pub fn validate(&self) -> Result<(), controller::Error> {
        if self.format_version != FORMAT_VERSION {
            return Err(controller::Error::invalid(
                "format_version",
                format!(
                    "this build reads version {FORMAT_VERSION}, the file has {}",
                    self.format_version
                ),
            ));
        }
        self.camera.validate("camera")?;
        self.gear.validate("gear")?;
        self.vision.validate("vision")?;
        self.pose.validate("pose")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = r#"{
        "format_version": 1,
        "camera": {"width_px": 1280, "height_px": 1024, "fx_px": 1250, "fy_px": 1250,
                   "cx_px": 640, "cy_px": 512, "elevation_deg": 20},
        "gear": {"rear_track_mm": 200, "front_to_rear_mm": 240, "front_tire_spacing_mm": 50,
                 "tire_radius_mm": 30, "tire_width_mm": 20}
    }"#;

    fn err(text: &str) -> String {
        Scene::parse(text, Path::new("s.json"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn minimal_scene_parses_with_defaults() {
        let s = Scene::parse(MIN, Path::new("s.json")).unwrap();
        assert_eq!(s.camera, Camera::default());
        assert_eq!(s.gear, GearGeometry::default());
    }

    #[test]
    fn errors_name_file_field_and_reason() {
        let e = err(&MIN.replace("\"fx_px\": 1250", "\"fx_px\": -5"));
        assert!(
            e.contains("s.json") && e.contains("camera.fx_px") && e.contains("positive"),
            "{e}"
        );
        let e = err(&MIN.replace(
            "\"tire_width_mm\": 20",
            "\"tire_width_mm\": 20, \"colour\": 3",
        ));
        assert!(e.contains("gear") && e.contains("colour"), "{e}");
        let e = err(&MIN.replace("\"elevation_deg\": 20", "\"elevation_deg\": \"up\""));
        assert!(e.contains("camera.elevation_deg"), "{e}");
        let e = err(&MIN.replace("\"format_version\": 1", "\"format_version\": 9"));
        assert!(e.contains("format_version"), "{e}");
        let e = err("{ not json");
        assert!(e.contains("s.json"), "{e}");
        let e = err(&MIN.replace("\"fy_px\": 1250,", ""));
        assert!(e.contains("fy_px"), "{e}");
    }
}
