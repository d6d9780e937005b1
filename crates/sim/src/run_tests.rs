use super::*;
use crate::detectors::DetectorSettings;

fn paper(plant: PlantKind) -> (Scenario, Detectors) {
    let s = Scenario::paper(plant);
    let d = Detectors::design(&s.params, &DetectorSettings::default(), s.t_s).unwrap();
    (s, d)
}

#[test]
fn run_is_a_pure_function_of_its_scenario() {
    let (mut s, d) = paper(PlantKind::Reduced);
    s.sigma_y = 1e-4;
    s.duration = 25.0;
    let grid = Grid {
        gammas: vec![1.0, 2.0],
        confirmations: vec![1, 10],
    };
    let a = run(&s, &d, &grid, None);
    let b = run(&s, &d, &grid, None);
    assert_eq!(a, b);
    s.noise_seed = 1;
    let c = run(&s, &d, &grid, None);
    assert_ne!(
        a.detectors[0].peak_ratio, c.detectors[0].peak_ratio,
        "noise follows the seed"
    );
}

#[test]
fn trace_records_every_sample_and_the_first_threshold() {
    let (mut s, d) = paper(PlantKind::Full);
    s.duration = 21.0;
    let mut trace = Trace::default();
    let grid = Grid {
        gammas: vec![1.0, 5.0],
        confirmations: vec![1],
    };
    let out = run(&s, &d, &grid, Some(&mut trace));
    assert_eq!(trace.len(), 21_000);
    assert_eq!(out.samples, 21_000);
    assert!((trace.t[20_000] - 20.0).abs() < 1e-9);
    assert!(
        trace.jammed[20_000] && !trace.jammed[19_999],
        "jam engages at the 20 s sample"
    );
    assert!(trace.fault_active[20_000]);
    // While jammed the measurement vibrates around the lock by at most a_v.
    let x_j = trace.x[20_000];
    let spread = trace.y[20_000..]
        .iter()
        .map(|y| (y - x_j).abs())
        .fold(0.0, f64::max);
    assert!(
        spread > 0.01 && spread <= 0.015,
        "vibration amplitude {spread}"
    );
    assert!(trace.p.iter().all(Option::is_some));
    let alarm = trace.alarms("pi").unwrap();
    let latency = out.detectors[0].scores[0].latency;
    let t_first_in_window = alarm[20_000..]
        .iter()
        .position(|&a| a)
        .map(|i| i as f64 * 1e-3);
    assert_eq!(latency.is_some(), t_first_in_window.is_some());
    if let (Some(l), Some(t)) = (latency, t_first_in_window) {
        assert!(
            (l - t).abs() < 1e-9,
            "trace alarms are the first grid point's: {l} vs {t}"
        );
    }
}

#[test]
fn reduced_plant_trace_has_no_pressure() {
    let (mut s, d) = paper(PlantKind::Reduced);
    s.duration = 0.1;
    let mut trace = Trace::default();
    run(&s, &d, &Grid::default(), Some(&mut trace));
    assert!(trace.p.iter().all(Option::is_none));
}

#[test]
fn diverged_run_is_data_not_a_panic() {
    let (mut s, d) = paper(PlantKind::Full);
    s.params.j = 1e-3;
    s.params.k_l = 0.0;
    let out = run(&s, &d, &Grid::default(), None);
    let div = out.diverged.expect("unstable physics diverges");
    assert!(out.samples < s.samples());
    assert!(div.t < 40.0);
}

#[test]
fn fault_free_run_scores_no_detection() {
    let (mut s, d) = paper(PlantKind::Reduced);
    s.fault = None;
    s.duration = 12.0;
    let out = run(&s, &d, &Grid::default(), None);
    assert_eq!(out.engaged, None);
    assert!((out.healthy_time - 12.0).abs() < 1e-9);
    for det in &out.detectors {
        assert_eq!(det.scores[0].detected, None);
        assert!(det.peak_ratio.unwrap() > 0.0);
    }
}
