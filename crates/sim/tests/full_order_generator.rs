//! The full-order residual generators (paper eq. 10, `eha_detect::FullOrder`) on the truth
//! plants of `eha_plant`.
//!
//! - On the reduced plant, the generator designed on the reduced model sees the load through
//!   `M(s)` and nothing else (the model is the plant: no tracking-lag term), up to the
//!   zero-order hold of its inputs (spec section 7).
//! - On the full plant at rest under a constant load, every design's estimate is the load.
//!
//! `cargo test --release -p eha-sim --test full_order_generator -- --nocapture` also prints
//! the design table (orders, poles, norms, noise gains) of the three designs.

use eha_detect::{
    Complex, DMatrix, DVector, DesignModel, Detector, FullOrder, FullOrderSettings, LinearDetector,
    RowDVector, SisoModel,
};
use eha_plant::{
    AeroLoad, ClosedLoop, FullPlant, LoadForm, Params, Plant, Prefilter, ReducedPlant, SquareWave,
};

const T_S: f64 = 1e-3;

/// RK4 substeps per sample, as the campaigns' RK4 integrator takes.
const SUBSTEPS: u32 = 16;

fn design_model(params: &Params) -> DesignModel {
    let red = params.reduced();
    DesignModel {
        mass: params.m,
        damping: red.c,
        stiffness: red.k,
    }
}

/// The full plant's linearisation (`Params::linearised_loop`) as a design model.
fn full_model(params: &Params) -> SisoModel {
    let (a, b, c) = params.linearised_loop();
    SisoModel::new(
        DMatrix::from_column_slice(4, 4, a.as_slice()),
        DVector::from_column_slice(b.as_slice()),
        RowDVector::from_row_slice(c.as_slice()),
        0.0,
    )
    .unwrap()
}

/// The three designs of the spec, with the norms against the full one; and the first two
/// with the full design's `rho = 4`, whose norms then measure the model alone (`M` is the
/// same).
fn designs(params: &Params) -> [(&'static str, FullOrder); 5] {
    let full = full_model(params);
    let k = design_model(params).stiffness;
    let build = |model: &SisoModel, rho| {
        let settings = FullOrderSettings {
            rho,
            ..FullOrderSettings::default()
        };
        FullOrder::new(model, k, settings, T_S, Some(&full)).unwrap()
    };
    let reduced = design_model(params).siso();
    [
        ("G(0) = 1", build(&SisoModel::static_unit(), None)),
        ("reduced", build(&reduced, None)),
        ("full", build(&full, None)),
        (
            "G(0) = 1, rho = 4",
            build(&SisoModel::static_unit(), Some(4)),
        ),
        ("reduced, rho = 4", build(&reduced, Some(4))),
    ]
}

/// One sample of a closed-loop run.
struct Sample {
    y: f64,
    u: f64,
    /// The load on the rod, `F_aero(x, v)`, N.
    load: f64,
    /// `x'` and `x_r'` at the sample (`x_r'` on the interval that starts there).
    rates: (f64, f64),
}

fn record<P: Plant<N>, const N: usize>(
    mut sim: ClosedLoop<P, N>,
    load: &AeroLoad,
    prefilter: &Prefilter,
    samples: usize,
) -> Vec<Sample> {
    (0..samples)
        .map(|_| {
            let (x, v, x_r) = (sim.position(), sim.velocity(), sim.reference());
            let sample = Sample {
                y: x,
                u: x_r,
                load: load.force(x, v),
                rates: (v, (sim.command() - x_r) / prefilter.tau_r),
            };
            sim.advance().unwrap();
            sample
        })
        .collect()
}

/// `M(s) = (w_f / (s + w_f))^rho` applied to `input`, linearly interpolated between the
/// samples, as a chain of first-order lags integrated by RK4 at `T_s / 16`: its value at each
/// sample. Interpolation error `T_s^2 F'' / 8`: below 1e-3 N for the loads here.
fn through_m(input: &[f64], w_f: f64, rho: usize, t_s: f64) -> Vec<f64> {
    let substeps = 16;
    let h = t_s / f64::from(substeps);
    let mut m = vec![0.0; rho];
    let rate = |m: &[f64], f: f64| -> Vec<f64> {
        (0..rho)
            .map(|i| w_f * (if i == 0 { f } else { m[i - 1] } - m[i]))
            .collect()
    };
    let mut out = Vec::with_capacity(input.len());
    for (k, &f0) in input.iter().enumerate() {
        out.push(m[rho - 1]);
        let f1 = input.get(k + 1).copied().unwrap_or(f0);
        for i in 0..substeps {
            let at = |s: f64| f0 + (f1 - f0) * (f64::from(i) + s) / f64::from(substeps);
            let add = |m: &[f64], k: &[f64], s: f64| -> Vec<f64> {
                m.iter().zip(k).map(|(m, k)| m + s * k).collect()
            };
            let k1 = rate(&m, at(0.0));
            let k2 = rate(&add(&m, &k1, h / 2.0), at(0.5));
            let k3 = rate(&add(&m, &k2, h / 2.0), at(0.5));
            let k4 = rate(&add(&m, &k3, h), at(1.0));
            for j in 0..rho {
                m[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
        }
    }
    out
}

/// The estimates of `detector` over the run.
fn estimates(detector: &LinearDetector, run: &[Sample]) -> Vec<f64> {
    let mut detector = detector.clone();
    run.iter().map(|s| detector.update(s.y, s.u)).collect()
}

/// The zero-order hold's bias to first order in `T_s`: each input held over a sample lags
/// its true value by `(t - t_k) w'`, on average `T_s w' / 2`. The strictly proper part of
/// the filter averages that; its direct term sees the sample itself, exact at `t_k`. So the
/// bias is `-(T_s / 2)` times the strictly proper part's response to the inputs' rates.
fn hold_bias(detector: &LinearDetector, run: &[Sample], t_s: f64) -> Vec<f64> {
    let mut detector = detector.clone();
    let [d_y, d_u] = detector.d();
    run.iter()
        .map(|s| {
            let (y_rate, u_rate) = s.rates;
            let proper = detector.update(y_rate, u_rate) - d_y * y_rate - d_u * u_rate;
            -0.5 * t_s * proper
        })
        .collect()
}

/// The largest `|F_hat - M F_aero|` of the reduced design on the reduced plant sampled at
/// `t_s` over four command steps: raw, less the hold's first-order bias, and where the loop
/// has settled (the last second before each step); and the spec's `k max|x_r'| t_s / 2`.
fn errors_on_the_reduced_plant(t_s: f64) -> [f64; 4] {
    let params = Params::default();
    // The restoring form, so that the load is a function of the state (eq. 19 with the exact
    // sign holds a stuck rod with a force between its bounds, which F_aero(x, 0) is not),
    // with alpha = 1 and a gradient large enough to matter: 0.2 m gives 400 N.
    let load = AeroLoad {
        k_aero: 2_000.0,
        alpha: 1.0,
        f_0: 25.0,
        v_s: 0.0,
        form: LoadForm::Restoring,
    };
    let prefilter = Prefilter::default();
    let sim = ClosedLoop::new(
        ReducedPlant::new(params, load),
        SquareWave::default(),
        prefilter,
        None,
        t_s,
        SUBSTEPS,
    );
    // Four command steps: up at 0 and 10 s, down at 5 and 15 s.
    let samples = (20.0 / t_s).round() as usize;
    let run = record(sim, &load, &prefilter, samples);
    let design = design_model(&params);
    let generator = FullOrder::new(
        &design.siso(),
        design.stiffness,
        FullOrderSettings::default(),
        t_s,
        None,
    )
    .unwrap();
    let loads: Vec<f64> = run.iter().map(|s| s.load).collect();
    let expected = through_m(&loads, generator.w_f(), generator.rho(), t_s);
    let got = estimates(generator.detector(), &run);
    let bias = hold_bias(generator.detector(), &run, t_s);

    let (mut raw, mut corrected, mut settled) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..run.len() {
        let error = got[k] - expected[k];
        raw = raw.max(error.abs());
        corrected = corrected.max((error - bias[k]).abs());
        if (k as f64 * t_s) % 5.0 >= 4.0 {
            settled = settled.max(error.abs());
        }
    }
    let max_rate = run.iter().fold(0.0f64, |m, s| m.max(s.rates.1.abs()));
    [
        raw,
        corrected,
        settled,
        design.stiffness * max_rate * t_s / 2.0,
    ]
}

#[test]
fn reduced_design_on_the_reduced_plant_sees_the_load_through_m() {
    let [raw, corrected, settled, spec_bias] = errors_on_the_reduced_plant(T_S);
    println!(
        "reduced design on the reduced plant: |F_hat - M F_aero| up to {raw:.3} N (spec's \
         k x_r' T_s / 2: {spec_bias:.1} N), {corrected:.3} N after the hold's first-order \
         bias, {settled:.1e} N settled"
    );
    // The tolerances and why:
    // - raw: the spec's k x_r' T_s / 2 (88.5 N) bounds it with room to spare. It is the u
    //   path's share alone; y is held too, and on a matching model the two shares cancel but
    //   for the direct term's: the bias is about -(T_s / 2) (M w_f^2 x' + (M F)'), measured
    //   7.7 N at x' = 0.38 m/s.
    // - corrected by that first-order estimate (`hold_bias`): what is left are the hold's
    //   terms in T_s^2, measured 0.42 N: 1 N, and at most a tenth of the raw error, says the
    //   estimate is the bias (and the halved period below, that the rest is of second order).
    // - settled (the last second before each step): the plant's RK4 error through the
    //   filter and the load's interpolation through M, measured 3e-5 N.
    assert!(raw < spec_bias, "{raw} N");
    assert!(
        corrected < 1.0 && corrected < 0.1 * raw,
        "{corrected} N of {raw} N"
    );
    assert!(settled < 1e-3, "{settled} N");
    // Halving T_s halves the bias and quarters what its first-order estimate leaves: both
    // are the hold's, not a mismatch between generator and plant.
    let [raw_half, corrected_half, _, _] = errors_on_the_reduced_plant(T_S / 2.0);
    println!("at T_s / 2: {raw_half:.3} N raw, {corrected_half:.4} N corrected");
    assert!((raw / raw_half - 2.0).abs() < 0.1, "{raw} / {raw_half}");
    assert!(
        (corrected / corrected_half - 4.0).abs() < 0.4,
        "{corrected} / {corrected_half}"
    );
}

/// `|H(e^{jwT})|` of the discrete filter's `y` column at `w` (rad/s).
fn discrete_gain(detector: &LinearDetector, w: f64) -> f64 {
    let ss = detector.state_space();
    let n = ss.a.nrows();
    let z = Complex::new(0.0, w * T_S).exp();
    let shifted = DMatrix::from_fn(n, n, |r, j| {
        (if r == j { z } else { Complex::new(0.0, 0.0) }) - ss.a[(r, j)]
    });
    let b = DMatrix::from_fn(n, 1, |r, _| Complex::new(ss.b[(r, 0)], 0.0));
    let x = shifted.lu().solve(&b).unwrap();
    let c = ss.c.map(|v| Complex::new(v, 0.0));
    ((c * x)[(0, 0)] + ss.d[(0, 0)]).norm()
}

/// Standard deviation of `F_hat` per metre of white noise on `y`: `sqrt(sum h_k^2)` over the
/// `y` column's impulse response.
fn white_noise_gain(detector: &LinearDetector) -> f64 {
    let mut detector = detector.clone();
    let mut sum = 0.0;
    for k in 0..20_000 {
        let h = detector.update(if k == 0 { 1.0 } else { 0.0 }, 0.0);
        sum += h * h;
    }
    sum.sqrt()
}

#[test]
fn every_design_reads_a_constant_load_on_the_full_plant_at_rest() {
    let params = Params::default();
    let force = 100.0;
    let load = AeroLoad {
        k_aero: 0.0,
        f_0: force,
        ..AeroLoad::NONE
    };
    let prefilter = Prefilter::default();
    // A constant command of 0.1 m (the square wave's first half lasts 5e5 s), 20 s: the
    // prefilter and the loop's slowest pole have decayed by e^-66 and e^-200.
    let command = SquareWave {
        amplitude: 0.1,
        period: 1e6,
    };
    let sim = ClosedLoop::new(
        FullPlant::new(params, load),
        command,
        prefilter,
        None,
        T_S,
        SUBSTEPS,
    );
    let run = record(sim, &load, &prefilter, 20_000);
    let rest = run.last().unwrap();
    let k = design_model(&params).stiffness;
    assert!(
        (rest.y - (0.1 - force / k)).abs() < 1e-12,
        "rest at {}",
        rest.y
    );

    // The paper's fault-free command steps on the full plant with the paper's load, for the
    // table's peak ratios.
    let paper_load = AeroLoad::default();
    let paper = record(
        ClosedLoop::new(
            FullPlant::new(params, paper_load),
            SquareWave::default(),
            prefilter,
            None,
            T_S,
            SUBSTEPS,
        ),
        &paper_load,
        &prefilter,
        20_000,
    );

    println!(
        "| design | order | rho | discrete poles | sup|M - M_full| | sup|MG^+ - M_full G_full^+| \
         | D_y (N/m) | |H_y| at Nyquist (N/m) | white-noise gain (N/m) | F_hat - F at rest (N) \
         | fault-free peak ratio, paper run 0-20 s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, generator) in designs(&params) {
        let detector = generator.detector();
        let at_rest = *estimates(detector, &run).last().unwrap();
        // Every design has unit gain at s = 0 and the full plant rests at x_r - F/k: the
        // estimate is the load to rounding (the state's cancellation of k x ~ 2.7e4 N).
        assert!(
            (at_rest - force).abs() < 1e-8,
            "{name}: {at_rest} N at rest under {force} N"
        );
        let poles: Vec<String> = generator
            .poles()
            .iter()
            .map(|p| {
                let z = (p * T_S).exp();
                format!("{:.6}{:+.6}j", z.re, z.im)
            })
            .collect();
        let norms = generator.norms().unwrap();
        let peak = estimates(detector, &paper)
            .iter()
            .zip(&paper)
            .map(|(f, s)| f.abs() / (5.0 * s.y.abs() + 100.0))
            .fold(0.0f64, f64::max);
        println!(
            "| {name} | {} | {} | {} | {:.4} | {:.4} | {:.4e} | {:.4e} | {:.4e} | {:.1e} | {:.2} |",
            detector.order(),
            generator.rho(),
            poles.join(", "),
            norms.m,
            norms.m_g_dagger,
            generator.continuous().d[(0, 0)],
            discrete_gain(detector, std::f64::consts::PI / T_S),
            white_noise_gain(detector),
            at_rest - force,
            peak,
        );
    }
}
