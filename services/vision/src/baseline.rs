//! The OpenCV baseline the issue measures against: `findCirclesGrid` (symmetric grid,
//! SimpleBlobDetector) for the dot centres and `solvePnP` with `SOLVEPNP_IPPE` for the pose, on
//! the same images. Used by the benches and the accuracy example; not by the vision loop.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use opencv::{
    calib3d,
    core::{Mat, Point2d, Point2f, Point3d, Size, Vector},
    prelude::*,
};
use servo_models::CameraModel;

use crate::GrayImage;

/// Dot centres (pixels) in OpenCV's order, or `None` when it finds no grid.
pub fn find_circles_grid(
    img: &GrayImage<'_>,
    rows: u32,
    cols: u32,
) -> opencv::Result<Option<Vec<[f64; 2]>>> {
    find_circles_grid_mat(&image_mat(img)?, rows, cols)
}

/// [`find_circles_grid`] on an OpenCV image.
pub fn find_circles_grid_mat(
    mat: &Mat,
    rows: u32,
    cols: u32,
) -> opencv::Result<Option<Vec<[f64; 2]>>> {
    let mut centres: Vector<Point2f> = Vector::new();
    let found =
        calib3d::find_circles_grid_def(mat, Size::new(cols as i32, rows as i32), &mut centres)?;
    Ok(found.then(|| centres.iter().map(|p| [p.x as f64, p.y as f64]).collect()))
}

/// `solvePnP` (IPPE) with the camera's matrix and distortion, pixel centres in object order.
pub fn solve_pnp_ippe(
    cam: &CameraModel,
    object: &[[f64; 2]],
    pixels: &[[f64; 2]],
) -> opencv::Result<Option<Isometry3<f64>>> {
    let obj: Vector<Point3d> = object
        .iter()
        .map(|o| Point3d::new(o[0], o[1], 0.0))
        .collect();
    let img: Vector<Point2d> = pixels.iter().map(|p| Point2d::new(p[0], p[1])).collect();
    let k = Mat::from_slice_2d(&cam.camera_matrix())?;
    let d = Mat::from_slice(&cam.distortion)?.try_clone()?;
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    if !calib3d::solve_pnp(
        &obj,
        &img,
        &k,
        &d,
        &mut rvec,
        &mut tvec,
        false,
        calib3d::SOLVEPNP_IPPE,
    )? {
        return Ok(None);
    }
    let v = |m: &Mat| -> opencv::Result<Vector3<f64>> {
        let mut d = Mat::default();
        m.convert_to(&mut d, opencv::core::CV_64F, 1.0, 0.0)?;
        let s = d.data_typed::<f64>()?;
        Ok(Vector3::new(s[0], s[1], s[2]))
    };
    let (r, t) = (v(&rvec)?, v(&tvec)?);
    Ok(Some(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_scaled_axis(r),
    )))
}

/// An OpenCV `Mat` over a packed image's pixels (copied when the image has a stride).
pub fn image_mat(img: &GrayImage<'_>) -> opencv::Result<Mat> {
    let (w, h, s) = (img.width(), img.height(), img.stride());
    let data: Vec<u8> = if s == w {
        img.data()[..w * h].to_vec()
    } else {
        (0..h).flat_map(|y| img.row(y).iter().copied()).collect()
    };
    Mat::new_rows_cols_with_data(h as i32, w as i32, &data)?.try_clone()
}
