//! Metrics against responses whose answers are known in closed form.

use canjoint_gateway::metrics::{
    FrictionScore, MetricsError, REVERSAL_HALF_WINDOW_S, SETTLING_BAND_FRAC, StepMetrics,
    TrackingMetrics, TrackingSeries, friction_score, improvement_pct, near_reversal_mask,
    overshoot_frac, reversal_times_s, rise_time_10_90_s, rms, rms_error, settling_time_s,
    time_to_fraction_s,
};

const DT_S: f64 = 1e-3;

fn times(n: usize) -> Vec<f64> {
    (0..n).map(|k| k as f64 * DT_S).collect()
}

/// `target·(1 − e^{−t/τ})`.
fn first_order(t_s: &[f64], tau_s: f64, target: f64) -> Vec<f64> {
    t_s.iter()
        .map(|t| target * (1.0 - (-t / tau_s).exp()))
        .collect()
}

/// Unit step response of `ω²/(s² + 2ζωs + ω²)`.
fn second_order(t_s: &[f64], zeta: f64, omega: f64) -> Vec<f64> {
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    t_s.iter()
        .map(|t| {
            let decay = (-zeta * omega * t).exp();
            1.0 - decay * ((wd * t).cos() + zeta * omega / wd * (wd * t).sin())
        })
        .collect()
}

#[test]
fn first_order_rise_time_is_2_197_tau() {
    for (tau_s, target) in [(0.02, 1.0), (0.1, -0.5), (0.005, 0.05)] {
        let t = times(2000);
        let y = first_order(&t, tau_s, target);
        let rise = rise_time_10_90_s(&t, &y, target).unwrap();
        assert!(
            (rise - 9.0_f64.ln() * tau_s).abs() < DT_S,
            "t90 − t10 = τ·ln 9"
        );
        assert!((rise - 2.197 * tau_s).abs() < DT_S, "τ {tau_s}: {rise}");
        let t90 = time_to_fraction_s(&t, &y, target, 0.9).unwrap();
        assert!(
            (t90 - std::f64::consts::LN_10 * tau_s).abs() < DT_S,
            "τ {tau_s}: t90 {t90}"
        );
    }
}

#[test]
fn first_order_settles_to_2_percent_at_3_912_tau() {
    let tau_s = 0.05;
    let t = times(2000);
    let y = first_order(&t, tau_s, 2.0);
    let settle = settling_time_s(&t, &y, 2.0, SETTLING_BAND_FRAC).unwrap();
    assert!((settle - 3.912 * tau_s).abs() < DT_S, "{settle}");
    // Never reaching the band, or never reaching 90 %, gives None.
    let short = &t[..100];
    assert_eq!(
        settling_time_s(short, &y[..100], 2.0, SETTLING_BAND_FRAC),
        None
    );
    assert_eq!(time_to_fraction_s(&t, &y, 3.0, 0.9), None);
    assert_eq!(rise_time_10_90_s(&t, &y, 0.0), None);
}

#[test]
fn times_are_measured_from_the_first_sample() {
    let t: Vec<f64> = times(1000).iter().map(|t| t + 12.5).collect();
    let y = first_order(&times(1000), 0.02, 1.0);
    let t90 = time_to_fraction_s(&t, &y, 1.0, 0.9).unwrap();
    assert!((t90 - std::f64::consts::LN_10 * 0.02).abs() < DT_S);
}

#[test]
fn second_order_overshoot_is_exp_of_minus_pi_zeta_over_sqrt() {
    for zeta in [0.2, 0.5, 0.7] {
        let t = times(5000);
        let y = second_order(&t, zeta, 30.0);
        let expected = (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
        assert!(
            (overshoot_frac(&y, 1.0) - expected).abs() < 1e-4,
            "ζ {zeta}"
        );
        let negative: Vec<f64> = y.iter().map(|v| -0.3 * v).collect();
        assert!((overshoot_frac(&negative, -0.3) - expected).abs() < 1e-4);
    }
    assert_eq!(
        overshoot_frac(&first_order(&times(100), 0.01, 1.0), 1.0),
        0.0
    );
    assert!(overshoot_frac(&[1.0], 0.0).is_nan());
}

#[test]
fn rms_and_improvement() {
    assert!((rms(&[3.0, -4.0]) - (12.5_f64).sqrt()).abs() < 1e-12);
    assert!((rms(&[2.0; 10]) - 2.0).abs() < 1e-12);
    assert!(rms(&[]).is_nan());
    assert!((rms_error(&[1.0, 2.0, 3.0], &[1.0, 0.0, 3.0]) - (4.0_f64 / 3.0).sqrt()).abs() < 1e-12);
    // A sine of amplitude A has RMS A/√2.
    let sine: Vec<f64> = times(1000)
        .iter()
        .map(|t| 0.3 * (std::f64::consts::TAU * t).sin())
        .collect();
    assert!((rms(&sine) - 0.3 / 2.0_f64.sqrt()).abs() < 1e-9);
    assert!((improvement_pct(2.0, 1.5) - 25.0).abs() < 1e-12);
    assert!((improvement_pct(2.0, 2.06) + 3.0).abs() < 1e-9);
}

#[test]
fn reversals_are_interpolated_sign_changes() {
    // v = cos(2π t): reversals at 0.25, 0.75, 1.25 s.
    let t = times(1500);
    let v: Vec<f64> = t
        .iter()
        .map(|t| (std::f64::consts::TAU * t).cos())
        .collect();
    let reversals = reversal_times_s(&t, &v);
    assert_eq!(reversals.len(), 3);
    for (found, expected) in reversals.iter().zip([0.25, 0.75, 1.25]) {
        assert!((found - expected).abs() < 1e-6, "{found}");
    }
    // Exact zeros are passed over, and touching zero without changing sign is no reversal.
    assert_eq!(
        reversal_times_s(&[0.0, 1.0, 2.0], &[1.0, 0.0, -1.0]),
        vec![1.0]
    );
    assert!(reversal_times_s(&[0.0, 1.0, 2.0], &[1.0, 0.0, 1.0]).is_empty());

    let mask = near_reversal_mask(&t, &v, REVERSAL_HALF_WINDOW_S);
    for (k, near) in mask.iter().enumerate() {
        let expected = [0.25, 0.75, 1.25]
            .iter()
            .any(|r| (t[k] - r).abs() <= REVERSAL_HALF_WINDOW_S - 1e-6);
        if expected {
            assert!(near, "t {}", t[k]);
        }
        let far = [0.25, 0.75, 1.25]
            .iter()
            .all(|r| (t[k] - r).abs() > REVERSAL_HALF_WINDOW_S + 1e-6);
        if far {
            assert!(!near, "t {}", t[k]);
        }
    }
    // 101 samples per window, give or take the two that sit on its edges.
    let count = mask.iter().filter(|m| **m).count();
    assert!((3 * 99..=3 * 101).contains(&count), "{count}");
}

#[test]
fn friction_score_separates_reversal_error_and_skips_start_up() {
    let t = times(3000);
    let v: Vec<f64> = t
        .iter()
        .map(|t| (std::f64::consts::TAU * t).sin())
        .collect();
    let truth: Vec<f64> = v.iter().map(|v| 2.0 * (v / 0.01).tanh() + v).collect();
    // The estimate is exact except for a 0.5 N·m error within 20 ms of each reversal and a
    // large start-up error in the first 0.1 s.
    let reversals = reversal_times_s(&t, &v);
    let estimate: Vec<f64> = t
        .iter()
        .zip(&truth)
        .map(|(t, f)| {
            let near = reversals.iter().any(|r| (t - r).abs() < 0.02);
            f + if *t < 0.1 {
                10.0
            } else if near {
                0.5
            } else {
                0.0
            }
        })
        .collect();
    let score: FrictionScore = friction_score(&t, &estimate, &truth, &v, 0.1);
    assert_eq!(score.samples, 2900);
    assert_eq!(score.reversals, 5);
    let near_errors = 5.0 * 39.0;
    let expected_rmse = 0.5 * (near_errors / 2900.0_f64).sqrt();
    assert!((score.rmse_nm - expected_rmse).abs() < 0.01, "{score:?}");
    let in_windows = 5.0 * 101.0;
    assert!((score.rmse_near_reversals_nm - 0.5 * (near_errors / in_windows).sqrt()).abs() < 0.01);
    assert!((score.normalised - score.rmse_nm / rms(&truth[100..])).abs() < 1e-12);
    assert!(friction_score(&[], &[], &[], &[], 0.1).rmse_nm.is_nan());
}

#[test]
fn step_metrics_of_a_first_order_velocity_response() {
    let (tau_s, vel, step_s) = (0.02, 0.5, 0.1);
    let t = times(1500);
    let since = |t: f64| (t - step_s).max(0.0);
    let qd: Vec<f64> = t
        .iter()
        .map(|t| vel * (1.0 - (-since(*t) / tau_s).exp()))
        .collect();
    let q: Vec<f64> = t
        .iter()
        .map(|t| vel * (since(*t) - tau_s * (1.0 - (-since(*t) / tau_s).exp())))
        .collect();
    let q_ref: Vec<f64> = t.iter().map(|t| vel * since(*t)).collect();
    let qd_ref: Vec<f64> = t
        .iter()
        .map(|t| if *t >= step_s { vel } else { 0.0 })
        .collect();
    let series = TrackingSeries::new(&t, &q, &q_ref, &qd, &qd_ref).unwrap();
    let m = StepMetrics::compute(&series, step_s, vel);
    assert!((m.rise_time_s.unwrap() - 2.197 * tau_s).abs() < DT_S);
    assert!((m.t90_s.unwrap() - std::f64::consts::LN_10 * tau_s).abs() < DT_S);
    assert!((m.settling_time_s.unwrap() - 3.912 * tau_s).abs() < DT_S);
    assert_eq!(m.overshoot_pct, 0.0);
    // The position lags by v·τ once settled.
    assert!(m.rms_pos_error_rad > 0.9 * vel * tau_s && m.rms_pos_error_rad < vel * tau_s);
    assert!(m.steady_rms_vel_error_rad_s < 1e-9);

    let json = serde_json::to_value(m).unwrap();
    for key in [
        "rise_time_s",
        "t90_s",
        "settling_time_s",
        "overshoot_pct",
        "rms_vel_error_rad_s",
        "rms_pos_error_rad",
    ] {
        assert!(json.get(key).is_some(), "{key}");
    }
}

#[test]
fn tracking_metrics_skip_the_start() {
    let t = times(3000);
    let q_ref: Vec<f64> = t
        .iter()
        .map(|t| 0.1 * (std::f64::consts::PI * t).sin())
        .collect();
    let qd_ref = vec![0.0; t.len()];
    // A constant 0.01 rad offset after 1 s, a big error before.
    let q: Vec<f64> = t
        .iter()
        .zip(&q_ref)
        .map(|(t, r)| r + if *t < 1.0 { 1.0 } else { 0.01 })
        .collect();
    let qd = vec![0.02; t.len()];
    let series = TrackingSeries::new(&t, &q, &q_ref, &qd, &qd_ref).unwrap();
    let m = TrackingMetrics::compute(&series, 1.0);
    assert_eq!(m.samples, 2000);
    assert!((m.rms_pos_error_rad - 0.01).abs() < 1e-12);
    assert!((m.max_abs_pos_error_rad - 0.01).abs() < 1e-12);
    assert!((m.rms_vel_error_rad_s - 0.02).abs() < 1e-12);
    assert!(TrackingMetrics::compute(&series, 0.0).max_abs_pos_error_rad > 0.9);
    let json = serde_json::to_value(m).unwrap();
    assert!(json.get("rms_vel_error_rad_s").is_some());
}

#[test]
fn tracking_series_must_have_equal_lengths() {
    let t = times(3);
    assert_eq!(
        TrackingSeries::new(&t, &[0.0; 3], &[0.0; 2], &[0.0; 3], &[0.0; 3]).unwrap_err(),
        MetricsError::LengthMismatch {
            name: "q_ref_rad",
            len: 2,
            expected: 3
        }
    );
    assert_eq!(
        TrackingSeries::new(&[], &[], &[], &[], &[]).unwrap_err(),
        MetricsError::Empty
    );
}
