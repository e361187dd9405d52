//! Unit tests of [`super`] (control).

use super::{ControlSection, ControllerKind, parse_complex};
use crate::Validate;

#[test]
fn smith_model_must_match_the_vision_period() {
    let mut c = ControlSection {
        controller: ControllerKind::Smith,
        vision_ticks: 8,
        ..ControlSection::default()
    };
    let mut issues = Vec::new();
    c.validate("control", &mut issues);
    assert!(issues.is_empty(), "{issues:?}");
    c.vision_ticks = 1;
    c.validate("control", &mut issues);
    assert_eq!(issues.len(), 1);
    assert!(
        format!("{:?}", issues[0]).contains("control.smith_a"),
        "{issues:?}"
    );
    c.poles[1] = "1.2".into();
    issues.clear();
    c.smith_a = 0.0;
    c.validate("control", &mut issues);
    assert!(
        format!("{issues:?}").contains("control.poles[1]"),
        "{issues:?}"
    );
}

#[test]
fn the_coasting_keys_are_checked_by_name() {
    let mut c = ControlSection::default();
    let mut issues = Vec::new();
    c.validate("control", &mut issues);
    assert!(issues.is_empty(), "{issues:?}");
    c.coast_s = -1.0;
    c.coast_max_mm = f64::NAN;
    c.coast_max_deg = 100.0;
    c.tracking.coast_jerk_sigma_m_s3 = 0.0;
    c.validate("control", &mut issues);
    let text = format!("{issues:?}");
    for key in [
        "control.coast_s",
        "control.coast_max_mm",
        "control.coast_max_deg",
        "control.tracking.coast_jerk_sigma_m_s3",
    ] {
        assert!(text.contains(key), "{key} not named: {text}");
    }
    // 0 turns coasting off.
    let off = ControlSection {
        coast_s: 0.0,
        ..ControlSection::default()
    };
    issues.clear();
    off.validate("control", &mut issues);
    assert!(issues.is_empty(), "{issues:?}");
}

#[test]
fn the_adaptive_gains_are_off_by_default_and_checked_by_name() {
    let c = ControlSection::default();
    assert!(!c.adaptive_gain.enabled && !c.tracking.adaptive_gain.enabled);
    let embedded = crate::SystemConfig::embedded().control;
    assert!(!embedded.adaptive_gain.enabled && !embedded.tracking.adaptive_gain.enabled);
    let text = |c: &ControlSection| {
        let mut issues = Vec::new();
        c.validate("control", &mut issues);
        format!("{issues:?}")
    };
    // Enabled, each with its own controller: valid.
    let mut p = ControlSection {
        controller: ControllerKind::P,
        ..ControlSection::default()
    };
    p.adaptive_gain.enabled = true;
    assert_eq!(text(&p), "[]");
    let mut t = ControlSection::default();
    t.tracking.adaptive_gain.enabled = true;
    assert_eq!(text(&t), "[]");
    // A constant gain (at_zero = at_infinity) needs no slope.
    p.adaptive_gain.at_infinity = p.adaptive_gain.at_zero;
    p.adaptive_gain.slope_at_zero = 0.0;
    assert_eq!(text(&p), "[]");
    // Bad values, each named; checked whether enabled or not.
    for (section, max) in [
        ("control.adaptive_gain", 10.0),
        ("control.tracking.adaptive_gain", 1.0),
    ] {
        let bad: [(&str, [f64; 3]); 7] = [
            ("at_zero", [0.0, 0.1, 0.01]),
            ("at_zero", [f64::NAN, 0.1, 0.01]),
            ("at_zero", [max * 1.5, 0.1, 0.01]),
            ("at_infinity", [0.3, 0.4, 0.01]),
            ("at_infinity", [0.3, -0.1, 0.01]),
            ("slope_at_zero", [0.3, 0.1, -1.0]),
            ("slope_at_zero", [0.3, 0.1, 0.0]),
        ];
        for (name, [l0, linf, slope]) in bad {
            let mut c = ControlSection::default();
            if section == "control.adaptive_gain" {
                c.adaptive_gain.at_zero = l0;
                c.adaptive_gain.at_infinity = linf;
                c.adaptive_gain.slope_at_zero = slope;
            } else {
                c.tracking.adaptive_gain.at_zero = l0;
                c.tracking.adaptive_gain.at_infinity = linf;
                c.tracking.adaptive_gain.slope_at_zero = slope;
            }
            let t = text(&c);
            let key = format!("{section}.{name}");
            assert!(
                t.contains(&key),
                "{l0} {linf} {slope}: {key} not named: {t}"
            );
        }
    }
    // Each section needs its controller.
    for kind in [
        ControllerKind::PolePlacement,
        ControllerKind::Smith,
        ControllerKind::Tracking,
    ] {
        let mut c = ControlSection {
            controller: kind,
            ..ControlSection::default()
        };
        c.adaptive_gain.enabled = true;
        assert!(
            text(&c).contains("control.adaptive_gain.enabled"),
            "{kind:?}"
        );
    }
    for kind in [
        ControllerKind::PolePlacement,
        ControllerKind::Smith,
        ControllerKind::P,
    ] {
        let mut c = ControlSection {
            controller: kind,
            ..ControlSection::default()
        };
        c.tracking.adaptive_gain.enabled = true;
        assert!(
            text(&c).contains("control.tracking.adaptive_gain.enabled"),
            "{kind:?}"
        );
    }
}

#[test]
fn an_adaptive_gain_table_reads_from_toml_and_unknown_keys_are_named() {
    let base = crate::DEFAULT_TOML.replace("controller = \"tracking\"", "controller = \"p\"");
    let text = format!("{base}\n[control.adaptive_gain]\nenabled = true\nat_zero = 0.5\n");
    let cfg = crate::SystemConfig::from_toml_str(&text, "t").expect("valid");
    let a = cfg.control.adaptive_gain;
    assert!(a.enabled && a.at_zero == 0.5);
    // The keys not given keep the defaults of their section.
    assert_eq!(
        a.at_infinity,
        super::AdaptiveGainSection::default().at_infinity
    );
    let text = format!("{base}\n[control.adaptive_gain]\nslope = 1.0\n");
    let err = crate::SystemConfig::from_toml_str(&text, "t").unwrap_err();
    assert!(err.to_string().contains("slope"), "{err}");
    // The tracking controller's table keeps its own defaults.
    let text = format!(
        "{}\n[control.tracking.adaptive_gain]\nenabled = true\n",
        crate::DEFAULT_TOML
    );
    let cfg = crate::SystemConfig::from_toml_str(&text, "t").expect("valid");
    assert_eq!(
        cfg.control.tracking.adaptive_gain.at_zero,
        super::TrackingAdaptiveGainSection::default().at_zero
    );
}

#[test]
fn complex_numbers_parse() {
    assert_eq!(parse_complex("0.15"), Ok((0.15, 0.0)));
    assert_eq!(parse_complex(" 0.36 + 0.15i"), Ok((0.36, 0.15)));
    assert_eq!(parse_complex("0.17-0.175i"), Ok((0.17, -0.175)));
    assert_eq!(parse_complex("-0.5j"), Ok((0.0, -0.5)));
    assert_eq!(parse_complex("1e-3+2e-3i"), Ok((1e-3, 2e-3)));
    assert!(parse_complex("abc").is_err());
    assert!(parse_complex("").is_err());
    assert!(parse_complex("0.1+xi").is_err());
}
