//! Inputs the fuzzers found (fuzz/, tools/fuzz.sh), kept as regression tests: each must give a
//! clear error, never an abort or a panic.

use servo_models::CameraModel;

/// `fuzz/artifacts/camera_yaml/crash-7dba753c…`: a camera matrix whose `rows` is not a number
/// (and which has two `rows`, no `data`). OpenCV read it as a matrix of absurd size and tried
/// to allocate about 86 GB (the sanitizer's allocator aborted). It must be refused.
#[test]
fn camera_matrix_with_a_non_numeric_size_is_an_error() {
    let text = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: v-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   daya: [ -0.1, 0.01, 0., 0., 0. ]\n";
    let r = CameraModel::from_yaml_str(text, "fuzz-camera.yaml");
    let e = r.expect_err("a camera matrix without numbers is refused");
    let msg = e.to_string();
    assert!(msg.contains("fuzz-camera.yaml"), "{msg}");
    assert!(
        msg.contains("camera_matrix") && msg.contains("rows"),
        "{msg}"
    );
}

/// The same guard on a size that is a number but an absurd one.
#[test]
fn camera_matrix_of_absurd_size_is_an_error_before_any_allocation() {
    let text = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 2000000000\n   cols: 2000000000\n   dt: d\n   data: [ 1. ]\n";
    let msg = CameraModel::from_yaml_str(text, "big.yaml")
        .expect_err("refused")
        .to_string();
    assert!(
        msg.contains("big.yaml") && msg.contains("camera_matrix"),
        "{msg}"
    );
}

/// `fuzz/artifacts/camera_yaml/timeout-dd635ca1…`: OpenCV 4.6's YAML parser loops forever on
/// a second `%YAML` directive glued to `---` followed by a line `.---`. Refused before OpenCV
/// sees it (without the guard this test never ends).
#[test]
fn a_second_yaml_directive_is_refused_instead_of_hanging_opencv() {
    let text = "%YAML:1.0\n---%YAML:10\n.---\nimage_width: 640\n";
    let msg = CameraModel::from_yaml_str(text, "loop.yaml")
        .expect_err("refused")
        .to_string();
    assert!(msg.contains("loop.yaml") && msg.contains("%YAML"), "{msg}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("loop.yaml");
    std::fs::write(&path, text).unwrap();
    let msg = CameraModel::read_yaml(&path)
        .expect_err("refused")
        .to_string();
    assert!(msg.contains("%YAML"), "{msg}");
}

/// `fuzz/artifacts/camera_yaml/timeout-…` (second run): document markers glued to text on two
/// lines, which OpenCV 4.6's parser also never returns from.
#[test]
fn text_glued_to_a_document_marker_is_refused_instead_of_hanging_opencv() {
    let text = "%YAML:1.0\n----image_w1.0\n----image_width: 64m\nag\n";
    let msg = CameraModel::from_yaml_str(text, "glued.yaml")
        .expect_err("refused")
        .to_string();
    assert!(
        msg.contains("glued.yaml") && msg.contains("line 2"),
        "{msg}"
    );
}

/// `fuzz/artifacts/camera_yaml/crash-…` (third run): a focal length of 0 was refused with
/// "camera parameter `fx`: ..." and no word of which file it came from.
#[test]
fn a_bad_camera_parameter_names_the_file() {
    let text = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 0., 0., 320., 0., 800., 240., 0., 0., 1. ]\n";
    let msg = CameraModel::from_yaml_str(text, "zero-fx.yaml")
        .expect_err("refused")
        .to_string();
    assert!(msg.contains("zero-fx.yaml") && msg.contains("fx"), "{msg}");
}

/// `fuzz/artifacts/camera_yaml/timeout-…` (fourth run): a malformed first line, another text
/// OpenCV 4.6's parser never returns from.
#[test]
fn a_malformed_yaml_directive_is_refused_instead_of_hanging_opencv() {
    let text = "%YAML:1.rows: 1\n   cols: 5\n   dt: d\n :1.-\nimage_width: 0.,0,0. ]";
    let msg = CameraModel::from_yaml_str(text, "directive.yaml")
        .expect_err("refused")
        .to_string();
    assert!(
        msg.contains("directive.yaml") && msg.contains("line 1"),
        "{msg}"
    );
}

/// `fuzz/artifacts/camera_yaml/timeout-…` (fifth run): a directive-like line (`%YM...`) after
/// the first, a fourth text OpenCV 4.6's parser never returns from.
#[test]
fn a_directive_after_the_first_line_is_refused_instead_of_hanging_opencv() {
    let text = "%YAML:1.0\n%YM--ix: !enc\n   rows: 3\n   cols:.0\n%YM--ix: !enc\n   rows: 3\n";
    let msg = CameraModel::from_yaml_str(text, "percent.yaml")
        .expect_err("refused")
        .to_string();
    assert!(
        msg.contains("percent.yaml") && msg.contains("line 2"),
        "{msg}"
    );
}
