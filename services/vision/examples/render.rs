//! Renders one test image of the default 5 x 5 target and writes it with its camera YAML and
//! target file, for `servo pose` by hand:
//!
//!     cargo run --release -p servo-vision --example render -- OUT_DIR [distance_m tilt_deg azimuth_deg roll_deg noise blur]
//!
//! Prints the true rvec and tvec (object in the camera frame).

use opencv::prelude::*;
use servo_config::target::TargetSpec;
use servo_vision::scene::{camera, pose, renderer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = std::path::PathBuf::from(
        args.first()
            .ok_or("usage: render OUT_DIR [distance tilt azimuth roll noise blur]")?,
    );
    let num = |i: usize, d: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (dist, tilt, az, roll, noise, blur) = (
        num(1, 0.6),
        num(2, 20.0),
        num(3, 30.0),
        num(4, 10.0),
        num(5, 0.0),
        num(6, 0.8),
    );
    std::fs::create_dir_all(&dir)?;
    let cam = camera(640);
    let target = TargetSpec::default();
    let truth = pose(dist, tilt, az, roll, [0.0, 0.0]);
    let img = renderer(cam, &target, noise, blur, 1).render_to_vec(&truth);
    let m = opencv::core::Mat::new_rows_cols_with_data(480, 640, &img)?.try_clone()?;
    opencv::imgcodecs::imwrite(dir.join("image.png"), &m, &opencv::core::Vector::new())?;
    cam.write_yaml(&dir.join("camera.yaml"))?;
    std::fs::write(
        dir.join("target.toml"),
        "rows = 5\ncols = 5\nspacing_m = 0.04\ndot_diameter_m = 0.02\npolarity = \"dark\"\n",
    )?;
    let r = truth.rotation.scaled_axis();
    let t = truth.translation.vector;
    println!(
        "rvec [{:.6}, {:.6}, {:.6}]  tvec [{:.6}, {:.6}, {:.6}]",
        r.x, r.y, r.z, t.x, t.y, t.z
    );
    Ok(())
}
