use std::path::Path;

use eha_detect::{Detector, LinearDetector};
use eha_plant::Params;
use eha_sim::{BUILTINS, DEFAULT_BUILTINS, DetectorSettings};

use crate::{Campaign, ConfigError};

const PAPER_FILE: &str = include_str!("../../../campaigns/paper.toml");

/// The paper's campaign without its `builtin` line: the default built-ins.
fn paper() -> String {
    let lines: Vec<&str> = PAPER_FILE
        .lines()
        .filter(|l| !l.starts_with("builtin = "))
        .collect();
    assert!(
        lines.len() < PAPER_FILE.lines().count(),
        "paper.toml lists its built-ins"
    );
    lines.join("\n") + "\n"
}

fn parse(text: &str) -> Result<Campaign, ConfigError> {
    Campaign::parse(text, Path::new("test.toml"))
}

fn message(text: &str) -> String {
    parse(text).unwrap_err().to_string()
}

/// The paper's campaign with `extra` appended after its `[detectors]` scalars.
fn with(extra: &str) -> String {
    let paper = paper();
    let at = paper
        .find("[detectors]")
        .expect("paper.toml has [detectors]");
    let end = paper[at..].find("\n[").map_or(paper.len(), |i| at + i);
    format!("{}\n{extra}\n{}", &paper[..end], &paper[end..])
}

/// A stable discrete filter with two states, as `[detectors.NAME]` lines.
fn mine(a: &str, b: &str) -> String {
    format!(
        "[detectors.mine]\ntime = \"discrete\"\na = {a}\nb = {b}\nc = [[-1e3, 2e3]]\nd = [[0.0, 0.0]]\n"
    )
}

const A: &str = "[[0.9, 0.05], [0.0, 0.8]]";
const B: &str = "[[0.1, -0.1], [0.2, -0.2]]";

#[test]
fn a_user_detector_is_scored_after_the_builtins() {
    let c = parse(&with(&mine(A, B))).unwrap();
    let names: Vec<String> = c
        .detectors()
        .unwrap()
        .names()
        .iter()
        .map(ToString::to_string)
        .collect();
    assert_eq!(names, ["pi", "fo", "mine"]);
    let only = parse(&with(&format!("builtin = [\"fo\"]\n{}", mine(A, B)))).unwrap();
    let names: Vec<String> = only
        .detectors()
        .unwrap()
        .names()
        .iter()
        .map(ToString::to_string)
        .collect();
    assert_eq!(names, ["fo", "mine"]);
}

#[test]
fn bad_detectors_are_refused_naming_the_key() {
    let cases: Vec<(String, &[&str])> = vec![
        (
            mine(A, "[[0.1, -0.1, 0.0], [0.2, -0.2, 0.0]]"),
            &[
                "`detectors.mine.b`",
                "must be 2 x 2 (the filter has 2 states), got 2 x 3",
            ],
        ),
        (
            mine("[[0.9, nan], [0.0, 0.8]]", B),
            &["`detectors.mine.a`", "entry (1, 2) is NaN"],
        ),
        (
            mine("[[1.25, 0.0], [0.0, 0.5]]", B),
            &["`detectors.mine`", "not stable", "1.25"],
        ),
        (
            mine("[[0.9, 0.05], [0.0]]", B),
            &["`detectors.mine.a`", "row 2 has 1 entries"],
        ),
        (
            mine(A, B).replace("\"discrete\"", "\"sampled\""),
            &["`detectors.mine.time`", "sampled"],
        ),
        (
            mine(A, B).replace("[detectors.mine]", "[detectors.pi]"),
            &["`detectors.pi`", "built-in", "PI observer"],
        ),
        (
            mine(A, B).replace("[detectors.mine]", "[detectors.My-Filter]"),
            &["`detectors.My-Filter`", "not a detector name"],
        ),
        (
            mine(A, B).replace("d = [[0.0, 0.0]]", "e = [[0.0, 0.0]]"),
            &["detectors.mine", "unknown field `e`"],
        ),
        (
            mine(A, B).replace("d = [[0.0, 0.0]]\n", ""),
            &["`detectors.mine.d`", "missing"],
        ),
        (
            "builtin = [\"pi\", \"pi\"]".into(),
            &["`detectors.builtin`", "`pi` is listed twice"],
        ),
        (
            "builtin = [\"eq99\"]".into(),
            &["`detectors.builtin`", "unknown built-in `eq99`"],
        ),
        (
            "builtin = []".into(),
            &["`detectors.builtin`", "no detector to score"],
        ),
        (
            "k_ff = 20.0".into(),
            &["unknown key `detectors.k_ff`", "k_f"],
        ),
        (
            "[detectors.mine]\nfile = \"no/such/file.json\"".into(),
            &["`detectors.mine.file`", "no/such/file.json"],
        ),
        (
            format!("{}file = \"x.json\"", mine(A, B)),
            &["`detectors.mine.file`", "not both"],
        ),
    ];
    for (extra, must) in cases {
        let msg = message(&with(&extra));
        for m in must {
            assert!(msg.contains(m), "{extra}\n-> {msg}\n(missing {m:?})");
        }
        assert!(msg.contains("test.toml"), "{msg}");
    }
}

/// Matrix rows as TOML, every entry in full round-trip precision.
fn rows(m: &nalgebra::DMatrix<f64>) -> String {
    let rows: Vec<String> = (0..m.nrows())
        .map(|i| {
            let row: Vec<String> = (0..m.ncols()).map(|j| format!("{:?}", m[(i, j)])).collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// `A = [[-l1, k], [0, -l2]]` held over `t_s`, in closed form: `exp(A t_s)` of an upper
/// triangular matrix, and `integral_0^t_s exp(A s) ds B` term by term.
fn zoh_closed_form(l1: f64, l2: f64, k: f64, b: [[f64; 2]; 2], t_s: f64) -> [[f64; 2]; 4] {
    let (e1, e2) = ((-l1 * t_s).exp(), (-l2 * t_s).exp());
    let ad = [[e1, k * (e1 - e2) / (l2 - l1)], [0.0, e2]];
    let (i1, i2) = ((1.0 - e1) / l1, (1.0 - e2) / l2);
    let i12 = k / (l2 - l1) * (i1 - i2);
    let bd = |c: usize| [i1 * b[0][c] + i12 * b[1][c], i2 * b[1][c]];
    let (b0, b1) = (bd(0), bd(1));
    [ad[0], ad[1], [b0[0], b1[0]], [b0[1], b1[1]]]
}

#[test]
fn a_continuous_detector_is_its_zero_order_hold() {
    let (l1, l2, k, b) = (30.0, 120.0, 15.0, [[30.0, -30.0], [50.0, -45.0]]);
    let t_s = 1e-3;
    let continuous = format!(
        "[detectors.cont]\ntime = \"continuous\"\na = [[{}, {k:?}], [0.0, {}]]\nb = [[{:?}, {:?}], [{:?}, {:?}]]\nc = [[-1e3, 5e2]]\nd = [[0.0, 1.0]]\n",
        -l1, -l2, b[0][0], b[0][1], b[1][0], b[1][1]
    );
    let z = zoh_closed_form(l1, l2, k, b, t_s);
    let discrete = format!(
        "[detectors.disc]\ntime = \"discrete\"\na = [[{:?}, {:?}], [{:?}, {:?}]]\nb = [[{:?}, {:?}], [{:?}, {:?}]]\nc = [[-1e3, 5e2]]\nd = [[0.0, 1.0]]\n",
        z[0][0], z[0][1], z[1][0], z[1][1], z[2][0], z[2][1], z[3][0], z[3][1]
    );
    let c = parse(&with(&format!("builtin = []\n{continuous}{discrete}"))).unwrap();
    let d = c.detectors().unwrap();
    let (mut cont, mut disc) = (d.list[0].1.clone(), d.list[1].1.clone());
    let (sc, sd) = (cont.state_space(), disc.state_space());
    for (x, y) in
        sc.a.iter()
            .chain(sc.b.iter())
            .zip(sd.a.iter().chain(sd.b.iter()))
    {
        assert!((x - y).abs() <= 1e-13 * y.abs().max(1e-3), "{x} vs {y}");
    }
    // A sanity check that the hold is not trivial: the continuous A is not what runs.
    assert!((sc.a[(0, 0)] - (-l1 * t_s).exp()).abs() < 1e-15);
    for i in 0..2_000 {
        let u = if (i / 300) % 2 == 0 { 0.1 } else { -0.05 };
        let y = 0.95 * u + 1e-4 * ((i as f64) * 0.37).sin();
        let (fc, fd) = (cont.update(y, u), disc.update(y, u));
        assert!(
            (fc - fd).abs() <= 1e-9 * fd.abs().max(1.0),
            "sample {i}: {fc} vs {fd}"
        );
    }
}

#[test]
fn a_detector_file_is_written_back_inline_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let fo = BUILTINS[1]
        .design(&Params::default(), &DetectorSettings::default(), 1e-3)
        .unwrap()
        .state_space();
    // JSON as Python's `json.dump` writes it: shortest round-trip floats.
    let json = format!(
        "{{\"time\": \"discrete\", \"a\": {}, \"b\": {}, \"c\": {}, \"d\": {}}}",
        rows(&fo.a),
        rows(&fo.b),
        rows(&fo.c),
        rows(&fo.d)
    );
    std::fs::write(dir.path().join("mine.json"), json).unwrap();
    let file = dir.path().join("campaign.toml");
    std::fs::write(&file, with("[detectors.mine]\nfile = \"mine.json\"")).unwrap();
    let c = Campaign::load(&file).unwrap();
    let resolved = c.resolved_toml();
    assert!(!resolved.contains("mine.json"), "{resolved}");
    assert!(resolved.contains("[detectors.mine]"), "{resolved}");
    // The resolved copy alone (no file beside it) gives the same detector, bit for bit.
    let again = Campaign::parse(&resolved, Path::new("/elsewhere/campaign.toml")).unwrap();
    let bits = |c: &Campaign| -> Vec<u64> {
        let d: LinearDetector = c.detectors().unwrap().list[2].1.clone();
        let s = d.state_space();
        s.a.iter()
            .chain(s.b.iter())
            .chain(s.c.iter())
            .chain(s.d.iter())
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&c), bits(&again));
    let built_in: Vec<u64> =
        fo.a.iter()
            .chain(fo.b.iter())
            .chain(fo.c.iter())
            .chain(fo.d.iter())
            .map(|v| v.to_bits())
            .collect();
    assert_eq!(bits(&c), built_in, "the file carried fo's matrices exactly");
    assert_eq!(again.resolved_toml(), resolved, "resolving is idempotent");

    // A NaN written by Python (`NaN`, not JSON) is refused naming the file.
    std::fs::write(
        dir.path().join("mine.json"),
        "{\"time\": \"discrete\", \"a\": [[NaN]]}",
    )
    .unwrap();
    let msg = Campaign::load(&file).unwrap_err().to_string();
    assert!(
        msg.contains("detectors.mine.file") && msg.contains("mine.json"),
        "{msg}"
    );
}

#[test]
fn spelling_out_the_default_builtins_resolves_like_leaving_them_out() {
    let default: Vec<String> = DEFAULT_BUILTINS
        .iter()
        .map(|b| format!("\"{b}\""))
        .collect();
    let spelt = parse(&with(&format!("builtin = [{}]", default.join(", ")))).unwrap();
    let plain = parse(&paper()).unwrap();
    assert_eq!(spelt.resolved_toml(), plain.resolved_toml());
    assert_eq!(plain.detectors().unwrap().names(), ["pi", "fo"]);
    // Every built-in can be chosen, and is then written out.
    let all: Vec<String> = BUILTINS.iter().map(|b| format!("\"{}\"", b.name)).collect();
    let every = parse(&with(&format!("builtin = [{}]", all.join(", ")))).unwrap();
    assert!(every.resolved_toml().contains("eq10_full"));
    let names: Vec<String> = every
        .detectors()
        .unwrap()
        .names()
        .iter()
        .map(|n| n.to_string())
        .collect();
    assert_eq!(names, ["pi", "fo", "eq10_reduced", "eq10_full"]);
    let reversed = parse(&with("builtin = [\"fo\", \"pi\"]")).unwrap();
    assert!(
        reversed
            .resolved_toml()
            .contains("builtin = [\"fo\", \"pi\"]")
    );
}

#[test]
fn the_example_campaign_parses_and_validates() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/user-detector/campaign.toml");
    let c = Campaign::load(&path).unwrap();
    let names: Vec<String> = c
        .detectors()
        .unwrap()
        .names()
        .iter()
        .map(ToString::to_string)
        .collect();
    assert!(names.len() >= 4, "{names:?}");
    assert!(
        names.contains(&"lowpass".to_string()) && names.contains(&"from_python".to_string()),
        "{names:?}"
    );
}

#[test]
fn user_detectors_keep_the_file_order() {
    let two = format!(
        "{}{}",
        mine(A, B).replace("detectors.mine", "detectors.zeta"),
        mine(A, B).replace("detectors.mine", "detectors.alpha")
    );
    let c = parse(&with(&format!("builtin = [\"fo\"]\n{two}"))).unwrap();
    assert_eq!(c.detectors().unwrap().names(), ["fo", "zeta", "alpha"]);
    // And so does the folder's copy, parsed again.
    let again = parse(&c.resolved_toml()).unwrap();
    assert_eq!(again.detectors().unwrap().names(), ["fo", "zeta", "alpha"]);
}

#[test]
fn the_hold_key_chooses_how_every_continuous_design_is_discretised() {
    let every = "builtin = [\"pi\", \"fo\", \"eq10_reduced\", \"eq10_full\"]";
    let cont = "[detectors.cont]\ntime = \"continuous\"\na = [[-30.0]]\nb = [[30.0, -30.0]]\nc = [[-1e3]]\nd = [[0.0, 0.0]]\n";
    let disc = "[detectors.disc]\ntime = \"discrete\"\na = [[0.5]]\nb = [[0.1, -0.1]]\nc = [[-1e3]]\nd = [[0.0, 0.0]]\n";
    let text = |hold: &str| with(&format!("{every}\n{hold}\n{cont}{disc}"));
    let zoh = parse(&text("")).unwrap();
    let foh = parse(&text("hold = \"foh\"")).unwrap();
    // Written out when it is not the default, and read back the same.
    assert!(foh.resolved_toml().contains("hold = \"foh\""));
    assert!(!zoh.resolved_toml().contains("hold"));
    assert_eq!(
        parse(&foh.resolved_toml()).unwrap().resolved_toml(),
        foh.resolved_toml()
    );
    // Spelling out the default resolves like leaving it out (the same outputs).
    let spelt = parse(&text("hold = \"zoh\"")).unwrap();
    assert_eq!(spelt.resolved_toml(), zoh.resolved_toml());
    // Every continuous design differs by its hold, as the hold's own discretisation of it; a
    // discrete user filter does not.
    let (z, f) = (zoh.detectors().unwrap(), foh.detectors().unwrap());
    let nominal = foh.nominal;
    let settings = |hold| DetectorSettings {
        hold,
        builtin: BUILTINS.iter().collect(),
        ..DetectorSettings::default()
    };
    for (i, (name, detector)) in f.list.iter().enumerate() {
        let other = &z.list[i].1;
        if name == "disc" {
            assert_eq!(detector, other, "{name}");
            continue;
        }
        assert_ne!(detector, other, "{name}: the hold changes it");
        // The same transition matrix (to rounding: `fo`'s zero-order hold is the spec's
        // closed form, its first-order hold a matrix exponential): the hold changes how the
        // inputs enter, not the dynamics.
        let (a, b) = (detector.state_space().a, other.state_space().a);
        assert!(
            a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= 1e-14),
            "{name}: {a} against {b}"
        );
        if let Some(b) = name.builtin() {
            let want = b
                .design(&nominal, &settings(eha_detect::Hold::First), 1e-3)
                .unwrap();
            assert_eq!(detector, &want, "{name}");
        }
    }
    let bad = message(&text("hold = \"linear\""));
    assert!(
        bad.contains("`detectors.hold`") && bad.contains("`zoh`") && bad.contains("`foh`"),
        "{bad}"
    );
}

#[test]
fn the_order_of_m_is_set_per_full_order_generator_and_checked() {
    let every = "builtin = [\"pi\", \"fo\", \"eq10_reduced\", \"eq10_full\"]";
    let text = |keys: &str| with(&format!("{every}\n{keys}"));
    let order = |c: &Campaign, name: &str| {
        let d = c.detectors().unwrap();
        d.list.iter().find(|(n, _)| n == name).unwrap().1.order()
    };
    let plain = parse(&text("")).unwrap();
    assert_eq!(
        (order(&plain, "eq10_reduced"), order(&plain, "eq10_full")),
        (2, 4)
    );
    // A larger rho: M(s) of that order, the filter one state longer per order; written out,
    // read back the same.
    let set = parse(&text("rho_reduced = 3\nrho_full = 5")).unwrap();
    assert_eq!(
        (order(&set, "eq10_reduced"), order(&set, "eq10_full")),
        (3, 5)
    );
    let resolved = set.resolved_toml();
    assert!(resolved.contains("rho_reduced = 3") && resolved.contains("rho_full = 5"));
    assert_eq!(parse(&resolved).unwrap().resolved_toml(), resolved);
    // The default spelt out resolves like leaving it out.
    let spelt = parse(&text("rho_reduced = 2\nrho_full = 4")).unwrap();
    assert_eq!(spelt.resolved_toml(), plain.resolved_toml());
    // Refused, naming the key: below the relative degree, a generator not scored, too many
    // states, not a whole number.
    for (keys, expected) in [
        (
            "rho_full = 3",
            &["`detectors.rho_full`", "relative degree 4", "at least 4"][..],
        ),
        (
            "rho_reduced = 1",
            &["`detectors.rho_reduced`", "relative degree 2"][..],
        ),
        ("rho_full = 9", &["`detectors.rho_full`", "9"][..]),
    ] {
        let m = message(&text(keys));
        for e in expected {
            assert!(m.contains(e), "{keys}: {m}");
        }
    }
    let unscored = message(&with("builtin = [\"pi\", \"eq10_reduced\"]\nrho_full = 5"));
    assert!(
        unscored.contains("`detectors.rho_full`") && unscored.contains("not scored"),
        "{unscored}"
    );
    let m = message(&text("rho_full = 4.5"));
    assert!(m.contains("rho_full"), "{m}");
}
