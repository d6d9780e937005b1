//! Tests of the full-order generators on the three design models of the spec and on a model
//! with a zero.

use super::*;
use crate::test_support::{T_S, paper_design, step_response};
use crate::{Detector, FirstOrder, FirstOrderSettings};

/// The full loop linearised at mid-stroke from the spec's section 1 and 4 (the same
/// equations as `eha_plant::Params::linearised_loop`, written out here from the spec: this
/// crate does not depend on the plant's).
fn full_loop() -> SisoModel {
    let (r, k_i, k_emf) = (1.5, 0.2, 4.2e-4);
    let d = 1.2e-6 / (2.0 * std::f64::consts::PI);
    let (mass, s, f_v, k_dp) = (100.0, 71e-4, 150.0, 0.01);
    let (k_p, k_d, b, v_0, l, j, k_l) = (20_000.0, 2_000.0, 1.0e9, 1.0e-4, 0.5, 1.0e-6, 1.0e-9);
    let inv_c = 2.0 * b / (v_0 + s * l / 2.0);
    let a = DMatrix::from_row_slice(
        4,
        4,
        &[
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            -f_v / mass,
            s / mass,
            0.0,
            0.0,
            -s * inv_c,
            -k_l * inv_c,
            d * inv_c,
            -k_i / r * k_p / j,
            -k_i / r * k_d / j,
            -k_dp * s / j,
            -k_i / r * k_emf / j,
        ],
    );
    let b = DVector::from_column_slice(&[0.0, 0.0, 0.0, k_i / r * k_p / j]);
    SisoModel::new(a, b, RowDVector::from_row_slice(&[1.0, 0.0, 0.0, 0.0]), 0.0).unwrap()
}

/// `60 (s + 5) / ((s + 10)(s + 30))`: unit gain, relative degree 1, a zero at -5 rad/s.
fn with_zero() -> SisoModel {
    let a = DMatrix::from_row_slice(2, 2, &[-10.0, 0.0, 0.0, -30.0]);
    let b = DVector::from_column_slice(&[1.0, 1.0]);
    SisoModel::new(a, b, RowDVector::from_row_slice(&[-15.0, 75.0]), 0.0).unwrap()
}

fn models() -> [(&'static str, SisoModel); 4] {
    [
        ("G(0) = 1", SisoModel::static_unit()),
        ("reduced", paper_design().siso()),
        ("full", full_loop()),
        ("with a zero", with_zero()),
    ]
}

fn design(model: &SisoModel) -> FullOrder {
    let k = paper_design().stiffness;
    FullOrder::new(model, k, FullOrderSettings::default(), T_S, None).unwrap()
}

#[test]
fn orders_relative_degrees_and_poles() {
    for ((name, model), (order, rho)) in models().iter().zip([(1, 1), (2, 2), (4, 4), (2, 1)]) {
        let generator = design(model);
        assert_eq!(generator.continuous().order(), order, "{name}");
        assert_eq!(generator.detector().order(), order, "{name}");
        assert_eq!(generator.rho(), rho, "{name}");
        // The discrete filter's poles are exp(p T_s): -w_f rho times, and the zeros of G. A
        // rho-fold pole is a Jordan block, whose eigenvalues rounding spreads by about
        // eps^(1/rho): compare the symmetric functions, trace and determinant.
        let expected: Vec<Complex<f64>> =
            generator.poles().iter().map(|p| (p * T_S).exp()).collect();
        let a = generator.detector().state_space().a;
        let trace: f64 = expected.iter().map(|z| z.re).sum();
        let det = expected
            .iter()
            .fold(Complex::new(1.0, 0.0), |acc, z| acc * z)
            .re;
        assert!(
            (a.trace() - trace).abs() < 1e-12,
            "{name}: trace {} vs {trace}",
            a.trace()
        );
        assert!((a.determinant() - det).abs() < 1e-12, "{name}");
    }
    let zeros = design(&with_zero()).poles();
    assert!(
        zeros
            .iter()
            .any(|p| (p - Complex::new(-5.0, 0.0)).norm() < 1e-12),
        "{zeros:?}"
    );
}

#[test]
fn recovers_a_constant_input_disturbance_in_steady_state() {
    let k = paper_design().stiffness;
    for (name, model) in models() {
        let gain = model.response(0.0).unwrap().re;
        for (u, d) in [(0.0, 0.004), (0.2, -0.0015), (-0.12, 0.03)] {
            let mut detector = design(&model).detector().clone();
            // The design model's own steady state under u + d.
            let y = gain * (u + d);
            let mut load = f64::NAN;
            for _ in 0..20_000 {
                load = detector.update(y, u);
            }
            assert!(
                (load / (-k * d) - 1.0).abs() < 1e-9,
                "{name}, u = {u}, d = {d}: {load}"
            );
        }
    }
    // And through the reduced model's transient from rest: r = M d exactly, so the estimate
    // settles on -k d with no trace of the step in u.
    let design_model = paper_design();
    for (u, d) in [(0.2, -0.0015), (-0.12, 0.03)] {
        let mut detector = design(&design_model.siso()).detector().clone();
        let mut load = f64::NAN;
        for y in step_response(&design_model, u + d, 10_000) {
            load = detector.update(y, u);
        }
        assert!(
            (load / (-k * d) - 1.0).abs() < 1e-9,
            "u = {u}, d = {d}: {load}"
        );
    }
}

#[test]
fn frequency_response_is_m_g_dagger_and_m() {
    let k = paper_design().stiffness;
    for (name, model) in models() {
        let generator = design(&model);
        for w in [0.01, 3.0, 20.0, 150.0, 1_000.0, 3_830.0] {
            // M(jw) from its formula, G(jw) by a complex solve on the model as given.
            let m = (Complex::new(20.0, 0.0) / Complex::new(20.0, w)).powi(generator.rho() as i32);
            let g = model.response(w).unwrap();
            let [y, u] = generator.response(w);
            let (want_y, want_u) = (-k * m / g, k * m);
            assert!(
                (y - want_y).norm() <= 1e-9 * want_y.norm(),
                "{name} at {w} rad/s: y column {y} vs {want_y}"
            );
            assert!(
                (u - want_u).norm() <= 1e-9 * want_u.norm(),
                "{name} at {w} rad/s: u column {u} vs {want_u}"
            );
        }
    }
}

/// The continuous filter driven by inputs held over each sample, integrated by RK4 with
/// `substeps` steps per sample: its output at the samples.
fn simulate(filter: &StateSpace, inputs: &[(f64, f64)], substeps: usize) -> Vec<f64> {
    let n = filter.order();
    let h = T_S / substeps as f64;
    let mut xi = DVector::zeros(n);
    let mut out = Vec::with_capacity(inputs.len());
    for &(y, u) in inputs {
        let w = DVector::from_column_slice(&[y, u]);
        out.push((&filter.c * &xi + &filter.d * &w)[0]);
        let forcing = &filter.b * &w;
        let f = |xi: &DVector<f64>| &filter.a * xi + &forcing;
        for _ in 0..substeps {
            let k1 = f(&xi);
            let k2 = f(&(&xi + &k1 * (h / 2.0)));
            let k3 = f(&(&xi + &k2 * (h / 2.0)));
            let k4 = f(&(&xi + &k3 * h));
            xi += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
    }
    out
}

#[test]
fn discrete_filter_is_the_zero_order_hold_of_the_continuous_one() {
    // A staircase in y and u, each held for a prime number of samples.
    let inputs: Vec<(f64, f64)> = (0..3_000)
        .map(|k| {
            let y = 0.2 * ((k / 37) as f64 * 1.3).sin();
            let u = 0.15 * ((k / 53) as f64 * 0.7).cos();
            (y, u)
        })
        .collect();
    for (name, model) in models() {
        let generator = design(&model);
        let mut detector = generator.detector().clone();
        let discrete: Vec<f64> = inputs.iter().map(|&(y, u)| detector.update(y, u)).collect();
        let fine = simulate(generator.continuous(), &inputs, 64);
        let scale = fine.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = discrete
            .iter()
            .zip(&fine)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        // RK4 at h = T_s / 64 on poles no faster than w_f: (w_f h)^4 ~ 1e-14 per step; measured
        // 1.2e-14 relative at worst (the full design).
        assert!(worst <= 1e-12 * scale, "{name}: {worst:e} N of {scale:e} N");
    }
}

#[test]
fn static_design_is_the_first_order_generator() {
    let design_model = paper_design();
    let generator = design(&SisoModel::static_unit());
    let reference = FirstOrder::new(design_model, FirstOrderSettings::default(), T_S)
        .unwrap()
        .detector()
        .unwrap();
    let (ours, theirs) = (generator.detector().state_space(), reference.state_space());
    // FirstOrder takes 1 - exp(-K_f T_s) from expm1, the zero-order hold from the
    // exponential of the augmented matrix: the same numbers to a few ulp.
    for (m, (a, b)) in [
        ("a", (&ours.a, &theirs.a)),
        ("b", (&ours.b, &theirs.b)),
        ("c", (&ours.c, &theirs.c)),
        ("d", (&ours.d, &theirs.d)),
    ] {
        assert_eq!(a.shape(), b.shape(), "{m}");
        for (x, y) in a.iter().zip(b.iter()) {
            assert!(
                (x - y).abs() <= 4.0 * f64::EPSILON * y.abs(),
                "{m}: {x} vs {y}"
            );
        }
    }
}

#[test]
fn reduced_design_passes_noise_at_m_w_f_squared() {
    // M G_r^dagger tends to w_f^2 M / k: F_hat follows y with -M w_f^2 N/m at once.
    let design_model = paper_design();
    let generator = design(&design_model.siso());
    let d_y = generator.continuous().d[(0, 0)];
    let want = -design_model.mass * 400.0;
    assert!((d_y / want - 1.0).abs() < 1e-12, "{d_y} vs {want}");
    assert!(generator.continuous().d[(0, 1)].abs() < 1e-300);
}

#[test]
fn a_model_with_another_static_gain_is_normalised() {
    let reduced = paper_design().siso();
    let doubled = SisoModel::new(
        reduced.a().clone(),
        reduced.b() * 2.0,
        reduced.c().clone(),
        0.0,
    )
    .unwrap();
    let (ours, theirs) = (design(&doubled), design(&reduced));
    assert!((ours.static_gain() - 2.0).abs() < 1e-12);
    assert!((theirs.static_gain() - 1.0).abs() < 1e-12);
    for w in [0.5, 20.0, 300.0] {
        let (a, b) = (ours.response(w), theirs.response(w));
        for (a, b) in a.iter().zip(&b) {
            assert!((a - b).norm() < 1e-12 * b.norm(), "at {w}");
        }
    }
}

#[test]
fn refuses_models_it_cannot_invert() {
    let k = paper_design().stiffness;
    let settings = FullOrderSettings::default();
    // 45/(s + 10) - 105/(s + 30): unit gain, a zero at +5 rad/s.
    let a = DMatrix::from_row_slice(2, 2, &[-10.0, 0.0, 0.0, -30.0]);
    let b = DVector::from_column_slice(&[1.0, 1.0]);
    let unstable = SisoModel::new(
        a.clone(),
        b.clone(),
        RowDVector::from_row_slice(&[45.0, -105.0]),
        0.0,
    )
    .unwrap();
    assert!((unstable.response(0.0).unwrap().re - 1.0).abs() < 1e-12);
    assert!(matches!(
        FullOrder::new(&unstable, k, settings, T_S, None),
        Err(DetectError::UnstableZero { re, im }) if (re - 5.0).abs() < 1e-9 && im.abs() < 1e-9
    ));
    // rho below the relative degree, and rho = 0.
    let short = FullOrderSettings {
        rho: Some(1),
        ..settings
    };
    assert!(matches!(
        FullOrder::new(&paper_design().siso(), k, short, T_S, None),
        Err(DetectError::RhoTooSmall {
            rho: 1,
            relative_degree: 2
        })
    ));
    let none = FullOrderSettings {
        rho: Some(0),
        ..settings
    };
    assert!(matches!(
        FullOrder::new(&SisoModel::static_unit(), k, none, T_S, None),
        Err(DetectError::RhoTooSmall {
            rho: 0,
            relative_degree: 0
        })
    ));
    // A larger rho is fine: one more pole at -w_f.
    let long = FullOrderSettings {
        rho: Some(3),
        ..settings
    };
    assert_eq!(
        FullOrder::new(&paper_design().siso(), k, long, T_S, None)
            .unwrap()
            .continuous()
            .order(),
        3
    );
    // An integrator, 1/s: no finite static gain.
    let integrator = SisoModel::new(
        DMatrix::zeros(1, 1),
        DVector::from_element(1, 1.0),
        RowDVector::from_element(1, 1.0),
        0.0,
    )
    .unwrap();
    assert!(matches!(
        FullOrder::new(&integrator, k, settings, T_S, None),
        Err(DetectError::StaticGain { gain }) if gain.is_infinite()
    ));
    // s / (s + 1): a zero at the origin, so G(0) = 0; and (s + 1e-13) / (s + 1), whose
    // static gain 1e-13 is zero for all a filter in the band can tell.
    let one = |v: f64| DMatrix::from_element(1, 1, v);
    let high_pass = SisoModel::new(
        one(-1.0),
        DVector::from_element(1, 1.0),
        RowDVector::from_element(1, -1.0),
        1.0,
    )
    .unwrap();
    assert!(matches!(
        FullOrder::new(&high_pass, k, settings, T_S, None),
        Err(DetectError::UnstableZero { re: 0.0, im: 0.0 })
    ));
    let almost = SisoModel::new(
        one(-1.0),
        DVector::from_element(1, 1.0),
        RowDVector::from_element(1, 1e-13 - 1.0),
        1.0,
    )
    .unwrap();
    assert!(matches!(
        FullOrder::new(&almost, k, settings, T_S, None),
        Err(DetectError::StaticGain { gain }) if (gain / 1e-13 - 1.0).abs() < 1e-3
    ));
    // G = 0.
    let nothing = SisoModel::new(a, b, RowDVector::zeros(2), 0.0).unwrap();
    assert!(matches!(
        FullOrder::new(&nothing, k, settings, T_S, None),
        Err(DetectError::StaticGain { gain: 0.0 })
    ));
    // Bad matrices.
    assert!(matches!(
        SisoModel::new(
            DMatrix::zeros(2, 2),
            DVector::zeros(3),
            RowDVector::zeros(2),
            0.0
        ),
        Err(DetectError::Shape {
            name: "b",
            rows: 2,
            got_rows: 3,
            ..
        })
    ));
    assert!(matches!(
        SisoModel::new(
            DMatrix::zeros(1, 1),
            DVector::zeros(1),
            RowDVector::zeros(1),
            f64::NAN
        ),
        Err(DetectError::NonFinite { name: "d" })
    ));
    // And the settings.
    let slow = FullOrderSettings {
        w_f: 0.0,
        ..settings
    };
    assert!(matches!(
        FullOrder::new(&SisoModel::static_unit(), k, slow, T_S, None),
        Err(DetectError::NonPositive { name: "w_f", .. })
    ));
}

#[test]
fn norms_against_the_full_design() {
    let k = paper_design().stiffness;
    let full = full_loop();
    let with_norms = |model: &SisoModel| {
        FullOrder::new(model, k, FullOrderSettings::default(), T_S, Some(&full))
            .unwrap()
            .norms()
            .unwrap()
    };
    let itself = with_norms(&full);
    assert!(itself.m == 0.0 && itself.m_g_dagger == 0.0, "{itself:?}");
    // Against closed forms on a grid ten times finer: M of order rho against order 4, and
    // M / G against M_full / G_full with G from complex solves. Where the sup is inside the
    // band, the design's grid (ratio 10^(1/400) = 1.0058 between points) misses the peak by
    // a few 1e-6 relative: measured 2.0e-6 for the reduced design's second norm.
    for (model, rho) in [(SisoModel::static_unit(), 1), (paper_design().siso(), 2)] {
        let norms = with_norms(&model);
        let (mut m, mut m_g) = (0.0f64, 0.0f64);
        for i in 0..16_001 {
            let w = 20.0 * 10f64.powf(4.0 * (i as f64 / 16_000.0 - 1.0));
            let lag = Complex::new(20.0, 0.0) / Complex::new(20.0, w);
            let (ours, reference) = (lag.powi(rho), lag.powi(4));
            m = m.max((ours - reference).norm());
            let g_dagger = |model: &SisoModel| 1.0 / model.response(w).unwrap();
            m_g = m_g.max((ours * g_dagger(&model) - reference * g_dagger(&full)).norm());
        }
        assert!(
            (norms.m / m - 1.0).abs() < 1e-5,
            "rho {rho}: {} vs {m}",
            norms.m
        );
        assert!(
            (norms.m_g_dagger / m_g - 1.0).abs() < 1e-5,
            "rho {rho}: {} vs {m_g}",
            norms.m_g_dagger
        );
    }
}

#[test]
fn discrete_norms_are_close_to_the_continuous_ones() {
    // Both sides of the discrete comparison carry the same hold, so what it measures is the
    // design model, as the continuous norms do, up to terms of order w_f T_s = 0.02.
    let k = paper_design().stiffness;
    let full = full_loop();
    let reference = FullOrder::new(&full, k, FullOrderSettings::default(), T_S, None).unwrap();
    let itself = discrete_norms(reference.detector(), reference.detector(), k, 20.0, T_S).unwrap();
    assert!(itself.m == 0.0 && itself.m_g_dagger == 0.0, "{itself:?}");
    for model in [SisoModel::static_unit(), paper_design().siso()] {
        let ours =
            FullOrder::new(&model, k, FullOrderSettings::default(), T_S, Some(&full)).unwrap();
        let continuous = ours.norms().unwrap();
        let discrete = discrete_norms(ours.detector(), reference.detector(), k, 20.0, T_S).unwrap();
        for (d, c) in [
            (discrete.m, continuous.m),
            (discrete.m_g_dagger, continuous.m_g_dagger),
        ] {
            assert!((d / c - 1.0).abs() < 0.03, "discrete {d} vs continuous {c}");
        }
    }
    // A response at a frequency: the discrete filter at z = e^(j w T_s) against the
    // continuous one at j w, close below w_f.
    let reduced = FullOrder::new(
        &paper_design().siso(),
        k,
        FullOrderSettings::default(),
        T_S,
        None,
    )
    .unwrap();
    for w in [0.1, 2.0, 10.0] {
        let [y, u] = reduced.detector().response(w, T_S).unwrap();
        let [yc, uc] = reduced.response(w);
        assert!((y - yc).norm() < 0.03 * yc.norm(), "y at {w}: {y} vs {yc}");
        assert!((u - uc).norm() < 0.03 * uc.norm(), "u at {w}: {u} vs {uc}");
    }
}
