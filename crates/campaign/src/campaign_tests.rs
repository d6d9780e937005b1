use super::*;

const PAPER: &str = include_str!("../../../campaigns/paper.toml");

fn parse(text: &str) -> Result<Campaign, ConfigError> {
    Campaign::parse(text, Path::new("test.toml"))
}

/// The paper file with one line replaced (or appended when `old` is empty).
fn paper_with(old: &str, new: &str) -> String {
    if old.is_empty() {
        format!("{PAPER}\n{new}\n")
    } else {
        assert!(PAPER.contains(old), "{old}");
        PAPER.replacen(old, new, 1)
    }
}

#[test]
fn paper_file_gives_the_paper_scenario() {
    let c = parse(PAPER).unwrap();
    let s = c.scenario(0);
    let expected = Scenario {
        noise_seed: s.noise_seed,
        ..Scenario::paper(PlantKind::Full)
    };
    assert_eq!(s, expected);
    assert_eq!(c.grid.gammas[0], 1.0);
}

#[test]
fn resolved_copy_reads_back_to_the_same_campaign() {
    let c = parse(PAPER).unwrap();
    let again = parse(&c.resolved_toml()).unwrap();
    assert_eq!(again.scenario(0), c.scenario(0));
    assert_eq!(again.grid, c.grid);
}

#[test]
fn scenarios_depend_on_seed_and_run_id_only() {
    let text = paper_with(
        "f_0 = 25.0",
        "f_0 = { dist = \"uniform\", min = 0.0, max = 50.0 }",
    );
    let c = parse(&text).unwrap();
    assert_eq!(c.scenario(5), c.scenario(5));
    assert_ne!(c.scenario(5).load.f_0, c.scenario(6).load.f_0);
    let other_seed = parse(&text.replace("seed = 1", "seed = 2")).unwrap();
    assert_ne!(c.scenario(5).load.f_0, other_seed.scenario(5).load.f_0);
    // Making another quantity random leaves this one's draws unchanged.
    let more = parse(&text.replace(
        "k_aero = 4.0",
        "k_aero = { dist = \"uniform\", min = 1, max = 8 }",
    ))
    .unwrap();
    assert_eq!(c.scenario(5).load.f_0, more.scenario(5).load.f_0);
    assert_ne!(c.scenario(5).load.k_aero, more.scenario(5).load.k_aero);
}

#[test]
fn fault_mix_follows_its_weights() {
    let text = paper_with("jam = 1.0", "jam = 1.0\nnone = 1.0\nforce = 2.0");
    let c = parse(&text).unwrap();
    let n = 4000;
    let (mut none, mut force) = (0, 0);
    for i in 0..n {
        match c.scenario(i).fault.map(|f| f.kind) {
            None => none += 1,
            Some(FaultKind::Force { .. }) => force += 1,
            _ => {}
        }
    }
    assert!((none as f64 / n as f64 - 0.25).abs() < 0.03, "{none}");
    assert!((force as f64 / n as f64 - 0.5).abs() < 0.03, "{force}");
}

fn message(text: &str) -> String {
    parse(text).unwrap_err().to_string()
}

#[test]
fn bad_files_name_the_file_and_the_key() {
    let unknown = message(&paper_with("k_aero = 4.0", "k_aer = 4.0"));
    assert!(
        unknown.contains("test.toml") && unknown.contains("k_aer"),
        "{unknown}"
    );
    let malformed = message("name = \"x\"\nseed = [");
    assert!(
        malformed.contains("test.toml") && malformed.contains("line"),
        "{malformed}"
    );
    let wrong_type = message(&paper_with("runs = 1", "runs = \"many\""));
    assert!(wrong_type.contains("runs"), "{wrong_type}");
    let negative = message(&paper_with("runs = 1", "runs = -5"));
    assert!(negative.contains("runs"), "{negative}");
    let cases = [
        ("duration_s = 40.0", "duration_s = -1.0", "duration_s"),
        ("t_s = 1e-3", "t_s = 0.0", "simulation.t_s"),
        ("plant = \"full\"", "plant = \"fast\"", "simulation.plant"),
        ("amplitude = 0.2", "amplitude = 0.3", "command.amplitude"),
        (
            "gammas = [1.0, 1.5, 2.0, 3.0]",
            "gammas = []",
            "decision.gammas",
        ),
        (
            "confirmations = [1, 10]",
            "confirmations = [0]",
            "decision.confirmations",
        ),
        // A point given twice was counted twice in one summary row, and not in the other.
        (
            "gammas = [1.0, 1.5, 2.0, 3.0]",
            "gammas = [1.0, 1.5, 1.0, 3.0]",
            "gamma = 1 is given twice",
        ),
        (
            "confirmations = [1, 10]",
            "confirmations = [1, 10, 10]",
            "n_c = 10 is given twice",
        ),
        ("jam = 1.0", "jam = 0.0", "fault.mix"),
        (
            "f_0 = 25.0",
            "f_0 = { dist = \"uniform\", min = 50.0, max = 0.0 }",
            "load.f_0",
        ),
        ("sigma_y = 0.0", "sigma_y = -1e-3", "sensor.sigma_y"),
        ("v_s = 0.0", "v_s = 0.0\nform = \"prose\"", "load.form"),
        ("q_d = 1e-7", "q_d = 0.0", "detectors.q_d"),
    ];
    for (old, new, key) in cases {
        let msg = message(&paper_with(old, new));
        assert!(
            msg.contains("test.toml") && msg.contains(key),
            "{new}: {msg}"
        );
    }
    let bulk = message(&paper_with(
        "",
        "[truth]\nb = { dist = \"normal\", mean = 1e9, sd = 4e8 }",
    ));
    assert!(
        bulk.contains("truth.b") && bulk.contains("truncate"),
        "{bulk}"
    );
    let missing = Campaign::load(Path::new("/nonexistent/campaign.toml"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("/nonexistent/campaign.toml"), "{missing}");
}

/// `integrator`: `auto` picks Lawson RK4 where it applies and RK4 elsewhere; `lawson` where
/// it does not apply is refused with the reason; the resolved copy records the choice.
#[test]
fn integrator_is_chosen_or_refused_with_a_reason() {
    let integrator = |text: &str| parse(text).unwrap().scenario(0).integrator;
    assert_eq!(integrator(PAPER), Integrator::Lawson { steps: 2 });
    let line = "integrator = \"lawson\"";
    let auto = paper_with(line, "integrator = \"auto\"");
    assert_eq!(integrator(&auto), Integrator::Lawson { steps: 2 });
    let without = paper_with("substeps = 2 ", "# substeps = 2 ");
    assert_eq!(integrator(&without), Integrator::Lawson { steps: 2 });
    let rk4 = paper_with(line, "integrator = \"rk4\"").replace("substeps = 2 ", "# ");
    assert_eq!(integrator(&rk4), Integrator::Rk4 { substeps: 16 });
    let varied = "alpha = { dist = \"uniform\", min = 0.9, max = 1.1 }";
    let auto_varied = paper_with("alpha = 1.0", varied).replace(line, "integrator = \"auto\"");
    let auto_varied = auto_varied.replace("substeps = 2 ", "# ");
    // Every load form and exponent in Lawson RK4; a smoothed sign too sharp for its step not.
    assert_eq!(integrator(&auto_varied), Integrator::Lawson { steps: 2 });
    let sharp = auto_varied.replace("v_s = 0.0", "v_s = 1e-5");
    assert_eq!(integrator(&sharp), Integrator::Rk4 { substeps: 16 });
    let resolved = parse(&sharp).unwrap().resolved_toml();
    assert!(resolved.contains("integrator = \"rk4\"") && resolved.contains("substeps = 16"));
    let smooth = paper_with("v_s = 0.0", "v_s = 0.01");
    assert_eq!(integrator(&smooth), Integrator::Lawson { steps: 2 });
    let restoring = paper_with("v_s = 0.0", "v_s = 1e-5\nform = \"restoring\"");
    assert_eq!(integrator(&restoring), Integrator::Lawson { steps: 2 });
    // A hinge load with alpha = 1: the restoring form is in the linear part, and so is eq.
    // 19's with the exact sign (its tangent with the sign of `v`); with `alpha != 1` or a
    // smoothed sign it stays in the remainder, too large for it.
    let hinge = paper_with("k_aero = 4.0", "k_aero = 3e4\nform = \"restoring\"");
    assert_eq!(integrator(&hinge), Integrator::Lawson { steps: 2 });
    let hinge_auto =
        paper_with("k_aero = 4.0", "k_aero = 3e4").replace(line, "integrator = \"auto\"");
    let hinge_auto = hinge_auto.replace("substeps = 2 ", "# ");
    assert_eq!(integrator(&hinge_auto), Integrator::Lawson { steps: 2 });
    let curved = hinge_auto.replace("alpha = 1.0", "alpha = 1.05");
    assert_ne!(curved, hinge_auto);
    assert_eq!(integrator(&curved), Integrator::Rk4 { substeps: 16 });
    let smoothed = hinge_auto.replace("v_s = 0.0", "v_s = 0.5");
    assert_ne!(smoothed, hinge_auto);
    assert_eq!(integrator(&smoothed), Integrator::Rk4 { substeps: 16 });

    let refused = [
        (paper_with("v_s = 0.0", "v_s = 1e-5"), "load.v_s = 0.00001"),
        (
            paper_with("k_aero = 4.0", "k_aero = 3e4").replacen("alpha = 1.0", "alpha = 1.05", 1),
            "remainder",
        ),
        (
            paper_with("plant = \"full\"", "plant = \"reduced\""),
            "reduced",
        ),
        (
            paper_with(line, "integrator = \"euler\""),
            "`euler`: allowed",
        ),
        (
            paper_with("substeps = 2 ", "substeps = 65 "),
            "simulation.substeps",
        ),
    ];
    for (text, why) in refused {
        let msg = message(&text);
        assert!(
            msg.contains("simulation.") && msg.contains(why),
            "{why}: {msg}"
        );
    }
}

/// `load.form` reaches every run's load and the resolved copy, `eq19` by default.
#[test]
fn load_form_reaches_the_runs_and_the_resolved_copy() {
    let eq19 = parse(PAPER).unwrap();
    assert_eq!(eq19.scenario(0).load.form, LoadForm::Eq19);
    assert!(eq19.resolved_toml().contains("form = \"eq19\""));
    let text = paper_with("v_s = 0.0", "v_s = 0.0\nform = \"restoring\"");
    let restoring = parse(&text).unwrap();
    assert_eq!(restoring.scenario(3).load.form, LoadForm::Restoring);
    let resolved = restoring.resolved_toml();
    assert!(resolved.contains("form = \"restoring\""), "{resolved}");
    let again = parse(&resolved).unwrap();
    assert_eq!(again.scenario(3).load, restoring.scenario(3).load);
}

#[test]
fn errors_cross_threads() {
    fn send_sync<T: Send + Sync + 'static>() {}
    send_sync::<ConfigError>();
}

/// Random and mutated campaign files never panic the parser or the validation: each is
/// either a campaign or an error that names the file.
#[test]
fn mutated_files_never_panic() {
    use rand::{RngExt, SeedableRng};
    let seeds = [
        PAPER,
        include_str!("../../../campaigns/robustness.toml"),
        include_str!("../../../campaigns/tune.toml"),
    ];
    let tokens = [
        "=",
        "[",
        "]",
        "{",
        "}",
        ",",
        "\"",
        "-",
        "0",
        "1e308",
        "-1e308",
        "nan",
        "inf",
        "1e-320",
        "dist",
        "\"normal\"",
        "\"uniform\"",
        "\"choice\"",
        "min",
        "max",
        "sd",
        "values",
        "[]",
        "[fault.mix]",
        "[truth]",
        "\n",
        "#",
        "true",
        "18446744073709551615",
        "-0.0",
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let (mut accepted, mut refused) = (0, 0);
    for i in 0..3000 {
        let mut text: Vec<String> = seeds[i % seeds.len()].lines().map(str::to_owned).collect();
        for _ in 0..rng.random_range(1..6) {
            let line = rng.random_range(0..text.len());
            match rng.random_range(0..5) {
                0 => drop(text.remove(line)),
                1 => text.insert(line, text[rng.random_range(0..text.len())].clone()),
                2 => {
                    // Replace one token of the line with another.
                    let mut words: Vec<String> = text[line].split(' ').map(str::to_owned).collect();
                    let w = rng.random_range(0..words.len());
                    words[w] = tokens[rng.random_range(0..tokens.len())].to_owned();
                    text[line] = words.join(" ");
                }
                3 => {
                    let cut = rng.random_range(0..=text[line].len());
                    if text[line].is_char_boundary(cut) {
                        text[line].truncate(cut);
                    }
                }
                _ => text[line].push_str(tokens[rng.random_range(0..tokens.len())]),
            }
            if text.is_empty() {
                text.push(String::new());
            }
        }
        let text = text.join("\n");
        let result = std::panic::catch_unwind(|| Campaign::parse(&text, Path::new("fuzz.toml")));
        match result {
            Ok(Ok(c)) => {
                accepted += 1;
                // An accepted campaign can sample its scenarios.
                let _ = c.scenario(0);
            }
            Ok(Err(e)) => {
                refused += 1;
                assert!(e.to_string().contains("fuzz.toml"), "{e}");
            }
            Err(_) => panic!("the parser panicked on:\n{text}"),
        }
    }
    assert!(
        accepted > 100 && refused > 100,
        "{accepted} accepted, {refused} refused"
    );
}

/// `auto`'s table: Lawson where its load form is and `K_aero` stays within what it was
/// measured accurate for (any size with `alpha = 1` and the exact sign or the restoring form),
/// RK4 at 16 substeps elsewhere (hinge loads with `alpha != 1` or a smoothed sign), RK4 at 3
/// for the reduced plant; a campaign file resolves through it.
#[test]
fn auto_follows_its_table() {
    let reach = |plant, lawson_load| Reach { plant, lawson_load };
    let full = PlantKind::Full;
    assert_eq!(auto(reach(full, true)), Integrator::LAWSON);
    assert_eq!(auto(reach(full, false)), Integrator::RK4);
    let reduced = Integrator::Rk4 { substeps: 3 };
    assert_eq!(auto(reach(PlantKind::Reduced, true)), reduced);
    assert_eq!(auto(reach(PlantKind::Reduced, false)), reduced);
    // The load's size decides through `lawson_takes_the_load`: 100 N at the stroke's end is
    // 428 N/m with alpha = 1.05 (L/2 = 0.25 m); with alpha = 1 and the exact sign the linear
    // part carries a load of any size (`FullPlant::lawson_tangent`).
    let bench = with_auto(include_str!("../../../campaigns/bench.toml"));
    let k_aero = "k_aero = { dist = \"uniform\", min = 2.0, max = 5.0 }";
    let at = |k: &str, alpha: &str| {
        let text = bench.replace(k_aero, &format!("k_aero = {k}")).replacen(
            "alpha = 1.0",
            &format!("alpha = {alpha}"),
            1,
        );
        assert_ne!(text, bench);
        parse(&text).unwrap().scenario(0).integrator
    };
    assert_eq!(at("428.0", "1.05"), Integrator::LAWSON);
    assert_eq!(at("430.0", "1.05"), Integrator::RK4);
    assert_eq!(at("400.0", "1.0"), Integrator::LAWSON);
    assert_eq!(at("401.0", "1.0"), Integrator::LAWSON);
    let restoring = |text: &str| text.replacen("[load]", "[load]\nform = \"restoring\"", 1);
    assert_eq!(
        parse(&restoring(&bench.replace(k_aero, "k_aero = 5e4")))
            .unwrap()
            .scenario(0)
            .integrator,
        Integrator::LAWSON
    );
    let hinge = hinge_campaign();
    let integrator = parse(&hinge).unwrap().scenario(0).integrator;
    assert_eq!(integrator, Integrator::LAWSON);
}

/// `campaigns/bench.toml` with a realistic hinge load (issue 14) and `auto`.
fn hinge_campaign() -> String {
    let bench = include_str!("../../../campaigns/bench.toml");
    let hinge = bench
        .replace(
            "k_aero = { dist = \"uniform\", min = 2.0, max = 5.0 }",
            "k_aero = { dist = \"uniform\", min = 1e4, max = 5e4 }",
        )
        .replace(
            "f_0 = { dist = \"uniform\", min = -60.0, max = 60.0 }",
            "f_0 = { dist = \"uniform\", min = -2000.0, max = 2000.0 }",
        )
        .replace("k_max = 5.0", "k_max = 6e4")
        .replace("f_0max = 100.0", "f_0max = 3000.0");
    assert_ne!(hinge, bench);
    with_auto(&hinge)
}

/// A campaign's text with `integrator = "auto"` and no `substeps`.
fn with_auto(text: &str) -> String {
    text.lines()
        .map(|line| {
            if line.starts_with("integrator =") {
                "integrator = \"auto\""
            } else if line.starts_with("substeps =") {
                ""
            } else {
                line
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The scheme `auto` picks meets the tolerances (1e-8 m, 1e-4 of the peak pressure, every
/// sample, against RK4 at 256 substeps) on the first runs of each shipped campaign, of the
/// realistic-hinge-load campaign and of a reduced-plant one.
#[test]
fn auto_meets_the_tolerances_on_each_shipped_campaigns_first_runs() {
    use eha_plant::reference_runs::{errors, integrated};
    use eha_plant::{FullPlant, LaneRun};
    let shipped = [
        ("paper", include_str!("../../../campaigns/paper.toml")),
        ("bench", include_str!("../../../campaigns/bench.toml")),
        (
            "robustness",
            include_str!("../../../campaigns/robustness.toml"),
        ),
        ("tune", include_str!("../../../campaigns/tune.toml")),
    ];
    let mut campaigns: Vec<(&str, String)> =
        shipped.iter().map(|(n, t)| (*n, with_auto(t))).collect();
    campaigns.push(("hinge", hinge_campaign()));
    let restoring = hinge_campaign().replacen("[load]", "[load]\nform = \"restoring\"", 1);
    campaigns.push(("restoring hinge", restoring));
    let reduced = with_auto(shipped[1].1).replace("plant = \"full\"", "plant = \"reduced\"");
    campaigns.push(("reduced bench", reduced));
    for (name, text) in &campaigns {
        let campaign = parse(text).unwrap();
        for id in 0..2 {
            let s = campaign.scenario(id);
            let run = LaneRun {
                plant: FullPlant::new(s.params, s.load),
                command: s.command,
                prefilter: s.prefilter,
                fault: s.fault,
            };
            let reduced = s.plant == PlantKind::Reduced;
            let samples = s.samples() as usize;
            let fine = Integrator::Rk4 { substeps: 256 };
            let fine = integrated(&run, reduced, fine, s.t_s, samples).unwrap();
            let coarse = integrated(&run, reduced, s.integrator, s.t_s, samples).unwrap();
            let e = errors(&coarse, &fine);
            assert!(
                e.meet_tolerances(),
                "{name} run {id} under {:?}: {e:?}",
                s.integrator
            );
        }
    }
}

#[test]
fn a_stop_table_resolves_with_its_first_look_and_reads_back() {
    let plain = parse(PAPER).unwrap();
    assert!(plain.stop.is_none());
    assert!(
        !plain.resolved_toml().contains("[stop]"),
        "files without one keep their copy"
    );
    let text = paper_with(
        "",
        "[stop]\ndetector = \"fo\"\ngamma = 1.0\nn_c = 1\nrelative_width = 0.25",
    );
    let c = parse(&text).unwrap();
    let rule = c.stop.clone().unwrap();
    assert_eq!(rule.detector, "fo");
    assert_eq!(rule.question, crate::Question::RelativeWidth(0.25));
    assert_eq!(rule.first_look, crate::DEFAULT_FIRST_LOOK);
    let copy = c.resolved_toml();
    assert!(
        copy.contains("[stop]") && copy.contains("first_look = 1000"),
        "{copy}"
    );
    assert_eq!(parse(&copy).unwrap().stop, Some(rule));
}

/// `campaigns/robustness.toml`: a box of 14 quantities and a mix of every fault kind.
const ROBUSTNESS: &str = include_str!("../../../campaigns/robustness.toml");

fn sobol(text: &str) -> Campaign {
    let text = text.replacen("\nruns = ", "\nsampling = \"sobol\"\nruns = ", 1);
    assert!(text.contains("sobol"));
    parse(&text).unwrap()
}

/// Under `sampling = "sobol"` the first 2^k runs put one value of every quantity in each of
/// the 2^k cells of equal probability (random sampling leaves cells empty and doubles
/// others), the fault mix follows its weights to within one run, and the resolved copy keeps
/// the setting.
#[test]
fn sobol_sampling_stratifies_every_quantity_and_the_fault_mix() {
    let c = sobol(ROBUSTNESS);
    let keys = c.sobol_keys();
    for key in [
        "b",
        "load.k_aero",
        "load.f_0",
        "command.amplitude",
        "fault.kind",
    ] {
        assert!(keys.contains(&key), "{key} in {keys:?}");
    }
    let n = 256u64;
    let scenarios: Vec<Scenario> = (0..n).map(|i| c.scenario(i)).collect();
    let quantities = c.fault_free_quantities();
    let continuous = |d: &Dist| !matches!(d, Dist::Choice { .. });
    for (key, dist) in quantities.iter().filter(|(_, d)| continuous(d)) {
        // The cell of a value: its probability level, through the inverse of the quantile.
        let level = |x: f64| {
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if dist.quantile(mid) < x {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            lo
        };
        let mut seen = vec![0u32; n as usize];
        for i in 0..n {
            let cell = (level(c.draw(i, key, dist)) * n as f64) as usize;
            seen[cell.min(n as usize - 1)] += 1;
        }
        let empty = seen.iter().filter(|c| **c == 0).count();
        assert!(empty == 0, "{key}: {empty} of {n} cells empty");
    }
    let f = &c.spec.fault.mix;
    let total = f.none + f.jam + f.friction + f.force;
    let count = |want: Option<&str>| {
        scenarios
            .iter()
            .filter(|s| {
                let kind = s.fault.as_ref().map(|f| match f.kind {
                    FaultKind::Jam { .. } => "jam",
                    FaultKind::Friction { .. } => "friction",
                    FaultKind::Force { .. } => "force",
                });
                kind == want
            })
            .count() as f64
    };
    for (kind, w) in [
        (None, f.none),
        (Some("jam"), f.jam),
        (Some("friction"), f.friction),
    ] {
        let expected = w / total * n as f64;
        assert!(
            (count(kind) - expected).abs() <= 1.0,
            "{kind:?}: {} vs {expected}",
            count(kind)
        );
    }
    let again = parse(&c.resolved_toml()).unwrap();
    assert_eq!(again.scenario(77), c.scenario(77));
    assert_eq!(again.sobol_keys(), c.sobol_keys());
    // The default is not written, so folders of random campaigns keep their campaign.toml.
    assert!(
        !parse(ROBUSTNESS)
            .unwrap()
            .resolved_toml()
            .contains("sampling")
    );
    assert!(parse(ROBUSTNESS).unwrap().sobol_keys().is_empty());
}

#[test]
fn an_unknown_sampling_is_refused_by_name() {
    let m =
        message(&paper_with("", "").replacen("\nruns = ", "\nsampling = \"halton\"\nruns = ", 1));
    assert!(m.contains("halton") && m.contains("sobol"), "{m}");
}

/// Run 160 of the hinge-load campaign: the rod rests at the edge of rest where eq. 19's load
/// helps it (`x < 0`, `v` decaying to zero from below) until a command edge at 20 s. Plain RK4
/// stops its `v` at a floor of about `ulp(x) / h`, which grows as the step shrinks and delays
/// the departure, so that halving its step does not converge there; with the position kept as
/// a compensated sum it does, and Lawson (`auto`), whose `v` has no floor, meets the
/// tolerances against that reference (`docs/accuracy.md`, "Hinge loads over 200 runs").
#[test]
fn at_the_edge_of_rest_the_compensated_reference_converges_and_lawson_meets_it() {
    use eha_plant::reference_runs::{compensated_trajectory, errors, integrated, trajectory};
    use eha_plant::{FullPlant, LaneRun};
    let campaign = parse(&hinge_campaign()).unwrap();
    let s = campaign.scenario(160);
    assert_eq!(s.integrator, Integrator::LAWSON);
    let run = LaneRun {
        plant: FullPlant::new(s.params, s.load),
        command: s.command,
        prefilter: s.prefilter,
        fault: s.fault,
    };
    // Up to 21 s: the departure at 20 s and what follows.
    let samples = 21_000;
    let plain = |n| trajectory(&run, s.t_s, n, samples).unwrap();
    let compensated = |n| compensated_trajectory(&run, s.t_s, n, samples).unwrap();
    let plain_halving = errors(&plain(128), &plain(256));
    let compensated_halving = errors(&compensated(128), &compensated(256));
    assert!(!plain_halving.meet_tolerances(), "{plain_halving:?}");
    assert!(
        compensated_halving.dx < 1e-9 && compensated_halving.meet_tolerances(),
        "{compensated_halving:?}"
    );
    let lawson = integrated(&run, false, s.integrator, s.t_s, samples).unwrap();
    let e = errors(&lawson, &compensated(256));
    assert!(e.meet_tolerances(), "{e:?}");
    let rk4 = errors(&plain(16), &compensated(256));
    assert!(!rk4.meet_tolerances(), "plain RK4 16 misses here: {rk4:?}");
}
