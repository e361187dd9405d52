//! OpenCV camera YAML (FileStorage keys `image_width`, `image_height`, `camera_matrix`,
//! `distortion_coefficients`), read and written through OpenCV's own FileStorage so files from
//! `calibrateCamera` tools and ours are interchangeable.

use std::path::Path;

use opencv::core::{
    self, FileNodeTraitConst, FileStorage, FileStorageTrait, FileStorageTraitConst, Mat,
    MatTraitConst,
};
use opencv::prelude::MatTraitConstManual;

use crate::{CameraModel, ModelError};

/// Largest `rows` or `cols` of a matrix in a camera file (the largest real one is 1 x 14).
const MAX_MATRIX_DIM: i32 = 16;

/// Refuses text that OpenCV 4.6's YAML parser never returns from (found by fuzzing, see
/// docs/RELIABILITY.md): document markers glued to text (`---%YAML:10`, `----image_w1.0`),
/// which with some following lines make `FileStorage::open` loop forever, and a `%YAML`
/// directive anywhere but alone on the first line. Files OpenCV writes start `%YAML:1.0` and
/// have `---` alone on its line.
fn refuse_parser_traps(text: &str, origin: &str) -> Result<(), ModelError> {
    let refuse = |line: usize, what: &str| {
        Err(ModelError::CameraFile {
            path: origin.into(),
            message: format!("line {line}: {what}"),
        })
    };
    if text.starts_with("%YAML") {
        let first = text.lines().next().unwrap_or("").trim_end();
        if first != "%YAML:1.0" && first != "%YAML 1.0" && first != "%YAML 1.2" {
            return refuse(
                1,
                "expected the directive `%YAML:1.0` alone on the first line",
            );
        }
    }
    for (i, line) in text.lines().enumerate() {
        if i > 0 && (line.contains("%YAML") || line.starts_with('%')) {
            return refuse(i + 1, "a %YAML directive after the first line");
        }
        if let Some(rest) = line.strip_prefix("---")
            && rest.chars().next().is_some_and(|c| !c.is_whitespace())
        {
            return refuse(i + 1, "text glued to the document marker `---`");
        }
    }
    Ok(())
}

impl CameraModel {
    /// Reads an OpenCV camera YAML (or XML/JSON) file.
    pub fn read_yaml(path: &Path) -> Result<Self, ModelError> {
        let name = path.display().to_string();
        if !path.is_file() {
            return Err(ModelError::CameraFile {
                path: name,
                message: "no such file".into(),
            });
        }
        if let Ok(text) = std::fs::read_to_string(path) {
            refuse_parser_traps(&text, &name)?;
        }
        let fs = FileStorage::new(path, core::FileStorage_Mode::READ as i32, "").map_err(|e| {
            ModelError::CameraFile {
                path: name.clone(),
                message: e.message,
            }
        })?;
        Self::from_storage(&fs, &name)
    }

    /// Parses the text of an OpenCV camera YAML; `origin` names it in errors.
    pub fn from_yaml_str(text: &str, origin: &str) -> Result<Self, ModelError> {
        refuse_parser_traps(text, origin)?;
        let flags = core::FileStorage_Mode::READ as i32 | core::FileStorage_Mode::MEMORY as i32;
        let fs = FileStorage::new(text, flags, "").map_err(|e| ModelError::CameraFile {
            path: origin.into(),
            message: e.message,
        })?;
        Self::from_storage(&fs, origin)
    }

    fn from_storage(fs: &FileStorage, origin: &str) -> Result<Self, ModelError> {
        let cv = |key: &'static str| {
            move |e: opencv::Error| ModelError::CameraFileKey {
                path: origin.into(),
                key,
                message: e.message,
            }
        };
        let missing = |key: &'static str| ModelError::CameraFileKey {
            path: origin.into(),
            key,
            message: "missing".into(),
        };
        if !fs.is_opened().unwrap_or(false) {
            return Err(ModelError::CameraFile {
                path: origin.into(),
                message: "could not be opened".into(),
            });
        }
        let int = |key: &'static str| -> Result<u32, ModelError> {
            let node = fs.get(key).map_err(cv(key))?;
            if node.is_none().map_err(cv(key))? {
                return Err(missing(key));
            }
            let v = node.to_f64().map_err(cv(key))?;
            if !((1.0..=65535.0).contains(&v) && v.fract() == 0.0) {
                return Err(ModelError::CameraFileKey {
                    path: origin.into(),
                    key,
                    message: format!("expected a positive integer, got {v}"),
                });
            }
            Ok(v as u32)
        };
        let mat = |key: &'static str| -> Result<Vec<f64>, ModelError> {
            let node = fs.get(key).map_err(cv(key))?;
            if node.is_none().map_err(cv(key))? {
                return Err(missing(key));
            }
            // OpenCV allocates the matrix from its `rows` and `cols` before reading any data:
            // a size that is not a small integer would ask for gigabytes (found by fuzzing).
            for dim in ["rows", "cols"] {
                let n = node.get(dim).map_err(cv(key))?;
                let ok = n.is_int().map_err(cv(key))?
                    && (1..=MAX_MATRIX_DIM).contains(&n.to_i32().map_err(cv(key))?);
                if !ok {
                    return Err(ModelError::CameraFileKey {
                        path: origin.into(),
                        key,
                        message: format!(
                            "expected an opencv-matrix with integer `{dim}` from 1 to {MAX_MATRIX_DIM}"
                        ),
                    });
                }
            }
            let m = node.mat().map_err(cv(key))?;
            if m.empty() {
                return Err(ModelError::CameraFileKey {
                    path: origin.into(),
                    key,
                    message: "expected an opencv-matrix".into(),
                });
            }
            let mut d = Mat::default();
            m.convert_to(&mut d, core::CV_64F, 1.0, 0.0)
                .map_err(cv(key))?;
            let d = d.try_clone().map_err(cv(key))?; // continuous
            Ok(d.data_typed::<f64>().map_err(cv(key))?.to_vec())
        };
        let width = int("image_width")?;
        let height = int("image_height")?;
        let k = mat("camera_matrix")?;
        if k.len() != 9 {
            return Err(ModelError::CameraFileKey {
                path: origin.into(),
                key: "camera_matrix",
                message: format!("expected 3 x 3 values, got {}", k.len()),
            });
        }
        if k[1].abs() > 1e-9
            || k[3] != 0.0
            || k[6] != 0.0
            || k[7] != 0.0
            || (k[8] - 1.0).abs() > 1e-12
        {
            return Err(ModelError::CameraFileKey {
                path: origin.into(),
                key: "camera_matrix",
                message: format!("expected [fx 0 cx; 0 fy cy; 0 0 1], got {k:?}"),
            });
        }
        let dist = match fs
            .get("distortion_coefficients")
            .map_err(cv("distortion_coefficients"))?
            .is_none()
        {
            Ok(true) => Vec::new(),
            _ => mat("distortion_coefficients")?,
        };
        let mut d5 = [0.0; 5];
        match dist.len() {
            0 | 4 | 5 | 8 | 12 | 14 => {}
            n => {
                return Err(ModelError::CameraFileKey {
                    path: origin.into(),
                    key: "distortion_coefficients",
                    message: format!("expected 4, 5, 8, 12 or 14 coefficients, got {n}"),
                });
            }
        }
        if dist.iter().skip(5).any(|c| *c != 0.0) {
            return Err(ModelError::CameraFileKey {
                path: origin.into(),
                key: "distortion_coefficients",
                message:
                    "only k1 k2 p1 p2 k3 are supported; the rational and prism terms must be zero"
                        .into(),
            });
        }
        for (o, v) in d5.iter_mut().zip(&dist) {
            *o = *v;
        }
        // A bad value is named with the file it came from (found by fuzzing).
        CameraModel::new(width, height, [k[0], k[4], k[2], k[5]], d5).map_err(|e| {
            ModelError::CameraFile {
                path: origin.into(),
                message: e.to_string(),
            }
        })
    }

    /// Writes this camera as an OpenCV camera YAML file.
    pub fn write_yaml(&self, path: &Path) -> Result<(), ModelError> {
        let name = path.display().to_string();
        let err = |e: opencv::Error| ModelError::CameraFile {
            path: name.clone(),
            message: e.message,
        };
        let mut fs =
            FileStorage::new(path, core::FileStorage_Mode::WRITE as i32, "").map_err(err)?;
        self.write_storage(&mut fs).map_err(err)?;
        fs.release().map_err(err)
    }

    /// This camera as the text of an OpenCV camera YAML file.
    pub fn to_yaml_string(&self) -> Result<String, ModelError> {
        let err = |e: opencv::Error| ModelError::CameraFile {
            path: "<memory>".into(),
            message: e.message,
        };
        let flags = core::FileStorage_Mode::WRITE as i32
            | core::FileStorage_Mode::MEMORY as i32
            | core::FileStorage_Mode::FORMAT_YAML as i32;
        let mut fs = FileStorage::new(".yaml", flags, "").map_err(err)?;
        self.write_storage(&mut fs).map_err(err)?;
        fs.release_and_get_string().map_err(err)
    }

    fn write_storage(&self, fs: &mut FileStorage) -> opencv::Result<()> {
        fs.write_i32("image_width", self.width as i32)?;
        fs.write_i32("image_height", self.height as i32)?;
        fs.write_mat("camera_matrix", &Mat::from_slice_2d(&self.camera_matrix())?)?;
        fs.write_mat(
            "distortion_coefficients",
            &Mat::from_slice_2d(&[self.distortion])?,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPENCV_SAMPLE: &str = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 8.1e+02, 0., 3.2e+02, 0., 7.9e+02, 2.4e+02, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n   data: [ -0.2, 0.1, 0.001, -0.002, 0.0 ]\n";

    #[test]
    fn reads_opencv_sample() {
        let c = CameraModel::from_yaml_str(OPENCV_SAMPLE, "sample").unwrap();
        assert_eq!(
            (c.width, c.height, c.fx, c.fy, c.cx, c.cy),
            (640, 480, 810.0, 790.0, 320.0, 240.0)
        );
        assert_eq!(c.distortion, [-0.2, 0.1, 0.001, -0.002, 0.0]);
    }

    #[test]
    fn file_round_trip() {
        let c = CameraModel::new(
            1280,
            1024,
            [1500.5, 1499.25, 640.1, 511.9],
            [-0.1, 0.05, 1e-4, -2e-4, 0.01],
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cam.yaml");
        c.write_yaml(&p).unwrap();
        assert_eq!(CameraModel::read_yaml(&p).unwrap(), c);
        let text = c.to_yaml_string().unwrap();
        assert!(text.contains("camera_matrix"), "{text}");
        assert_eq!(CameraModel::from_yaml_str(&text, "mem").unwrap(), c);
    }

    #[test]
    fn missing_key_is_named() {
        let text = OPENCV_SAMPLE.replace("image_height: 480\n", "");
        let e = CameraModel::from_yaml_str(&text, "sample").unwrap_err();
        assert!(e.to_string().contains("`image_height`"), "{e}");
        let e = CameraModel::read_yaml(Path::new("/nonexistent/cam.yaml")).unwrap_err();
        assert!(e.to_string().contains("no such file"), "{e}");
    }
}
