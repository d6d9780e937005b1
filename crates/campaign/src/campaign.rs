//! Validation of a campaign file into a resolved [`Campaign`], and sampling of its runs.

use std::path::{Path, PathBuf};

use eha_detect::{FirstOrderSettings, FullOrderSettings, KalmanWeights};
use eha_plant::{
    AeroLoad, Fault, FaultKind, Integrator, LAWSON_REMAINDER_FORCE, LAWSON_SMOOTH_STIFFNESS,
    LoadForm, Params, Prefilter, SquareWave,
};
use eha_sim::{DetectorName, DetectorSettings, Detectors, Grid, LoadBounds, PlantKind, Scenario};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::dist::{Dist, check_weights, index_at, pick};
use crate::error::ConfigError;
use crate::spec::{CampaignSpec, Sampling};
use crate::stop::StopRule;

/// Allowed range of each plant parameter: (name, lowest, highest). "Positive" is written as
/// the smallest positive double.
const POSITIVE: f64 = f64::MIN_POSITIVE;
const PARAM_RANGES: [(&str, f64, f64); 16] = [
    ("r", POSITIVE, f64::INFINITY),
    ("k_i", POSITIVE, f64::INFINITY),
    ("k_emf", 0.0, f64::INFINITY),
    ("d", POSITIVE, f64::INFINITY),
    ("m", POSITIVE, f64::INFINITY),
    ("s", POSITIVE, f64::INFINITY),
    ("f_v", 0.0, f64::INFINITY),
    ("k_dp", 0.0, f64::INFINITY),
    ("k_p", POSITIVE, f64::INFINITY),
    ("k_d", 0.0, f64::INFINITY),
    ("l_m", 0.0, f64::INFINITY),
    ("b", POSITIVE, f64::INFINITY),
    ("v_0", POSITIVE, f64::INFINITY),
    ("l", POSITIVE, f64::INFINITY),
    ("j", POSITIVE, f64::INFINITY),
    ("k_l", 0.0, f64::INFINITY),
];

/// Fault kinds in the order of the mix weights.
const KINDS: [&str; 4] = ["none", "jam", "friction", "force"];

/// A validated campaign: everything needed to produce run `i`'s scenario.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// The file it came from.
    pub source: PathBuf,
    /// The file as read, with every default filled in (written next to the results).
    pub spec: CampaignSpec,
    pub name: String,
    pub seed: u64,
    pub runs: u64,
    pub plant: PlantKind,
    /// How the truth plant is integrated (`simulation.integrator`, resolved).
    pub integrator: Integrator,
    /// The nominal parameters: the detectors are designed on these.
    pub nominal: Params,
    truth: Vec<(&'static str, Dist)>,
    pub detector_settings: DetectorSettings,
    pub grid: Grid,
    pub bounds: LoadBounds,
    /// The stopping rule (`[stop]`), if the campaign runs until a question is answered;
    /// `runs` is then the most it runs.
    pub stop: Option<StopRule>,
    fault_weights: [f64; 4],
    /// Under `sampling = "sobol"`, the keys of the quantities that are coordinates of the
    /// Sobol points, coordinate `i` for key `i` ([`Campaign::sobol_keys`]); empty otherwise.
    sobol_keys: Vec<&'static str>,
}

impl Campaign {
    /// Read and validate a campaign file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse and validate campaign text; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let spec: CampaignSpec = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        Self::resolve(spec, path)
    }

    /// Validate a parsed campaign.
    pub fn resolve(spec: CampaignSpec, path: &Path) -> Result<Self, ConfigError> {
        let invalid = |key: &str, message: String| ConfigError::Invalid {
            path: path.to_owned(),
            key: key.to_owned(),
            message,
        };
        let check = |key: &str, dist: &Dist, lo: f64, hi: f64| {
            dist.check(lo, hi).map_err(|m| invalid(key, m))
        };
        let in_range = |key: &str, v: f64, lo: f64, hi: f64| check(key, &Dist::fixed(v), lo, hi);

        if spec.name.trim().is_empty() {
            return Err(invalid("name", "must not be empty".into()));
        }
        if spec.runs == 0 {
            return Err(invalid("runs", "must be at least 1".into()));
        }
        let sim = &spec.simulation;
        let plant = match sim.plant.as_str() {
            "full" => PlantKind::Full,
            "reduced" => PlantKind::Reduced,
            other => {
                return Err(invalid(
                    "simulation.plant",
                    format!("`{other}`: allowed `full` or `reduced`"),
                ));
            }
        };
        in_range("simulation.t_s", sim.t_s, 1e-6, 0.1)?;
        in_range("duration_s", spec.duration_s, sim.t_s, 1e6)?;

        // Nominal parameters: defaults overridden by the file.
        let mut nominal = Params::default();
        let overrides = param_overrides(&spec);
        for (name, value) in overrides {
            let (_, lo, hi) = range_of(name);
            in_range(&format!("nominal.{name}"), value, lo, hi)?;
            *param_mut(&mut nominal, name) = value;
        }
        let mut truth = Vec::new();
        for (name, dist) in truth_dists(&spec) {
            let (_, lo, hi) = range_of(name);
            check(&format!("truth.{name}"), &dist, lo, hi)?;
            truth.push((name, dist));
        }
        let half_stroke = 0.5 * nominal.l;

        let load = &spec.load;
        check("load.k_aero", &load.k_aero.0, 0.0, 1e6)?;
        check("load.alpha", &load.alpha.0, 0.1, 4.0)?;
        check("load.f_0", &load.f_0.0, -1e5, 1e5)?;
        in_range("load.v_s", load.v_s, 0.0, 10.0)?;
        if LoadForm::from_name(&load.form).is_none() {
            return Err(invalid(
                "load.form",
                format!("`{}`: allowed `eq19` or `restoring`", load.form),
            ));
        }

        let integrator = integrator(&spec, plant).map_err(|(key, m)| invalid(key, m))?;

        let cmd = &spec.command;
        // The command must stay inside the stroke with room for the load's static deflection.
        check(
            "command.amplitude",
            &cmd.amplitude.0,
            -0.95 * half_stroke,
            0.95 * half_stroke,
        )?;
        check("command.period", &cmd.period.0, 2.0 * sim.t_s, 1e6)?;
        in_range("command.tau_r", spec.command.tau_r, 1e-4, 100.0)?;
        check(
            "sensor.sigma_y",
            &spec.sensor.sigma_y.0,
            0.0,
            0.1 * half_stroke,
        )?;

        let f = &spec.fault;
        let weights = [f.mix.none, f.mix.jam, f.mix.friction, f.mix.force];
        check_weights(&weights, 4).map_err(|m| {
            invalid(
                "fault.mix",
                format!("{m} (keys: none, jam, friction, force)"),
            )
        })?;
        check("fault.onset_s", &f.onset_s.0, 0.0, 1e6)?;
        check("fault.duration_s", &f.duration_s.0, sim.t_s, 1e9)?;
        in_range("fault.jam.lock_at_onset", f.jam.lock_at_onset, 0.0, 1.0)?;
        check(
            "fault.jam.position",
            &f.jam.position.0,
            -0.95 * half_stroke,
            0.95 * half_stroke,
        )?;
        check(
            "fault.jam.vibration",
            &f.jam.vibration.0,
            0.0,
            0.5 * half_stroke,
        )?;
        check(
            "fault.friction.multiplier",
            &f.friction.multiplier.0,
            1.0,
            1e4,
        )?;
        check("fault.force.force", &f.force.force.0, -1e6, 1e6)?;

        let d = &spec.detectors;
        in_range("detectors.k_f", d.k_f, 1e-3, 0.5 / sim.t_s)?;
        let w_f = d.w_f.unwrap_or(d.k_f);
        in_range("detectors.w_f", w_f, 1e-3, 0.5 / sim.t_s)?;
        in_range("detectors.q_x", d.q_x, 0.0, 1e6)?;
        in_range("detectors.q_v", d.q_v, 0.0, 1e6)?;
        in_range("detectors.q_d", d.q_d, 1e-30, 1e6)?;
        in_range("detectors.r_y", d.r_y, 1e-30, 1e6)?;
        let (first_order, pi) = (
            FirstOrderSettings { k_f: d.k_f },
            KalmanWeights {
                q_x: d.q_x,
                q_v: d.q_v,
                q_d: d.q_d,
                r_y: d.r_y,
            },
        );
        let t_s = sim.t_s;
        let mut spec = spec;
        let dir = crate::detectors_spec::campaign_dir(path);
        let builtin = crate::detectors_spec::builtins(&mut spec.detectors)
            .map_err(|(key, m)| invalid(&key, m))?;
        let hold = crate::detectors_spec::hold(&mut spec.detectors)
            .map_err(|(key, m)| invalid(&key, m))?;
        let user = crate::detectors_spec::user_detectors(&mut spec.detectors, &dir, t_s, hold)
            .map_err(|(key, m)| invalid(&key, m))?;
        if builtin.is_empty() && user.is_empty() {
            return Err(invalid(
                "detectors.builtin",
                "no detector to score: list a built-in or give a table [detectors.NAME]".into(),
            ));
        }
        let mut detector_settings = DetectorSettings {
            first_order,
            pi,
            full_order: FullOrderSettings { w_f, rho: None },
            builtin,
            user,
            hold,
            rho_reduced: spec.detectors.rho_reduced,
            rho_full: spec.detectors.rho_full,
        };
        crate::detectors_spec::orders_of_m(
            &mut spec.detectors,
            &mut detector_settings,
            &nominal,
            t_s,
        )
        .map_err(|(key, m)| invalid(&key, m))?;

        let dec = &spec.decision;
        in_range("decision.k_max", dec.k_max, 0.0, 1e9)?;
        in_range("decision.f_0max", dec.f_0max, 1e-9, 1e9)?;
        in_range("decision.t_grace_s", dec.t_grace_s, 0.0, 1e6)?;
        if dec.gammas.is_empty() {
            return Err(invalid(
                "decision.gammas",
                "the threshold grid is empty: give at least one gamma > 0".into(),
            ));
        }
        for g in &dec.gammas {
            in_range("decision.gammas", *g, 1e-9, 1e9)?;
        }
        if dec.confirmations.is_empty() || dec.confirmations.contains(&0) {
            return Err(invalid(
                "decision.confirmations",
                "give at least one confirmation count, each >= 1 sample".into(),
            ));
        }
        // Each grid point is one row of the summary, found again by its (gamma, n_c) when the
        // results are assembled: a point given twice would be counted twice in one row.
        if let Some(g) = repeated(&dec.gammas, |a, b| a.to_bits() == b.to_bits()) {
            return Err(invalid(
                "decision.gammas",
                format!("gamma = {g} is given twice: give each threshold once"),
            ));
        }
        if let Some(n) = repeated(&dec.confirmations, |a, b| a == b) {
            return Err(invalid(
                "decision.confirmations",
                format!("n_c = {n} is given twice: give each confirmation count once"),
            ));
        }
        let grid = Grid {
            gammas: dec.gammas.clone(),
            confirmations: dec.confirmations.clone(),
        };
        let bounds = LoadBounds {
            k_max: dec.k_max,
            f_0max: dec.f_0max,
        };
        let names: Vec<DetectorName> = detector_settings
            .builtin
            .iter()
            .map(|b| b.detector_name())
            .chain(detector_settings.user.iter().map(|u| u.name.clone()))
            .collect();
        let stop = match spec.stop.as_mut() {
            Some(stop) => Some(
                crate::stop::resolve(stop, &names, &grid).map_err(|(key, m)| invalid(&key, m))?,
            ),
            None => None,
        };

        // The resolved campaign records what `auto` and the default steps became.
        spec.simulation.integrator = integrator.name().into();
        spec.simulation.substeps = Some(integrator.steps());
        let mut campaign = Self {
            source: path.to_owned(),
            integrator,
            name: spec.name.clone(),
            seed: spec.seed,
            runs: spec.runs,
            plant,
            nominal,
            truth,
            detector_settings,
            grid,
            bounds,
            stop,
            fault_weights: weights,
            sobol_keys: Vec::new(),
            spec,
        };
        if campaign.spec.sampling == Sampling::Sobol {
            campaign.sobol_keys = campaign.drawn_keys();
            if campaign.sobol_keys.len() > crate::qmc::DIMENSIONS as usize {
                return Err(invalid(
                    "sampling",
                    format!(
                        "{} randomised quantities, a Sobol point has at most {}",
                        campaign.sobol_keys.len(),
                        crate::qmc::DIMENSIONS
                    ),
                ));
            }
        }
        // The observer's Riccati equation must be solvable for these settings.
        campaign
            .detectors()
            .map_err(|e| invalid("detectors", e.to_string()))?;
        Ok(campaign)
    }

    /// The same campaign with another run count (the command line's `--runs`).
    pub fn with_runs(mut self, runs: u64) -> Result<Self, ConfigError> {
        if runs == 0 {
            return Err(ConfigError::Invalid {
                path: self.source.clone(),
                key: "runs (--runs)".into(),
                message: "must be at least 1".into(),
            });
        }
        self.runs = runs;
        self.spec.runs = runs;
        Ok(self)
    }

    /// The campaign's detectors, designed once on the nominal model.
    pub fn detectors(&self) -> Result<Detectors, eha_detect::DetectError> {
        Detectors::design(
            &self.nominal,
            &self.detector_settings,
            self.spec.simulation.t_s,
        )
    }

    /// The resolved campaign as TOML, every default written out.
    pub fn resolved_toml(&self) -> String {
        toml::to_string(&self.spec).expect("a campaign spec always serialises")
    }

    /// The scenario of run `run_id`: a function of (seed, run id) only. With `sampling =
    /// "random"` each quantity draws from its own generator (ChaCha8 keyed by the seed and the
    /// quantity's name, stream = run id), so making one quantity random leaves every other
    /// draw unchanged. With `sobol`, run `run_id` is point `run_id` of the campaign's
    /// scrambled Sobol sequence ([`crate::qmc`]), one coordinate per randomised quantity
    /// ([`Campaign::sobol_keys`]); the sensor noise stays random.
    pub fn scenario(&self, run_id: u64) -> Scenario {
        self.scenario_with(run_id, |key, dist| self.draw(run_id, key, dist))
    }

    /// Run `run_id`'s draw of the quantity drawn under `key` (as [`Campaign::scenario`] draws
    /// it): its own ChaCha8 generator keyed by the seed and `key`, on stream = run id; or,
    /// under `sobol` sampling, the inverse distribution function at the run's Sobol
    /// coordinate for `key`.
    pub fn draw(&self, run_id: u64, key: &str, dist: &Dist) -> f64 {
        match self.sobol_coordinate(run_id, key) {
            Some(u) => dist.quantile(u),
            None => self.draw_independent(run_id, key, dist),
        }
    }

    /// Run `run_id`'s independent draw of the quantity drawn under `key`, whatever the
    /// campaign's `sampling`: [`Campaign::draw`] under `random`. For estimators that assume
    /// independent runs (importance sampling, `eha-rare`), which a Sobol point's coordinates
    /// are not.
    pub fn draw_independent(&self, run_id: u64, key: &str, dist: &Dist) -> f64 {
        dist.sample(&mut self.rng(run_id, key))
    }

    /// Run `run_id`'s sensor-noise seed (random under either sampling).
    pub fn noise_seed(&self, run_id: u64) -> u64 {
        self.rng(run_id, "noise").next_u64()
    }

    /// Under `sobol` sampling, the keys of the quantities that are coordinates of the Sobol
    /// points, in coordinate order ([`Campaign::drawn_keys`]); empty under `random`.
    pub fn sobol_keys(&self) -> &[&'static str] {
        &self.sobol_keys
    }

    /// Run `run_id`'s Sobol coordinate of `key`, if the campaign samples it quasi-randomly.
    fn sobol_coordinate(&self, run_id: u64, key: &str) -> Option<f64> {
        let dimension = self.sobol_keys.iter().position(|k| *k == key)?;
        Some(crate::qmc::point(self.seed, run_id, dimension as u32))
    }

    /// Every quantity a run can draw that is not fixed, in a fixed order: the fault-free
    /// ones ([`Campaign::fault_free_quantities`]), then the fault's: its kind (where the mix
    /// has more than one), onset, duration, and each kind's own (where the mix draws that
    /// kind). The coordinates of a Sobol point, in this order: the first, best-distributed
    /// coordinates go to the quantities every run draws.
    pub fn drawn_keys(&self) -> Vec<&'static str> {
        let f = &self.spec.fault;
        let w = |kind: usize| self.fault_weights[kind] > 0.0;
        let random = |d: &Dist| !matches!(d, Dist::Fixed { .. });
        let mut keys: Vec<&'static str> = self
            .fault_free_quantities()
            .into_iter()
            .map(|(key, _)| key)
            .collect();
        if self.fault_weights.iter().filter(|x| **x > 0.0).count() > 1 {
            keys.push("fault.kind");
        }
        let faulty = w(1) || w(2) || w(3);
        let lock = f.jam.lock_at_onset;
        let candidates = [
            ("fault.onset_s", faulty && random(&f.onset_s.0)),
            ("fault.duration_s", faulty && random(&f.duration_s.0)),
            ("fault.jam.lock", w(1) && lock > 0.0 && lock < 1.0),
            (
                "fault.jam.position",
                w(1) && lock < 1.0 && random(&f.jam.position.0),
            ),
            ("fault.jam.vibration", w(1) && random(&f.jam.vibration.0)),
            (
                "fault.friction.multiplier",
                w(2) && random(&f.friction.multiplier.0),
            ),
            ("fault.force.force", w(3) && random(&f.force.force.0)),
        ];
        keys.extend(candidates.iter().filter(|(_, on)| *on).map(|(k, _)| *k));
        keys
    }

    /// The scenario of run `run_id` with every distributed quantity's value given by
    /// `draw(key, dist)` (keys as [`Campaign::fault_free_quantities`] names them; the fault's
    /// kind and lock, and the noise seed, are drawn as in [`Campaign::scenario`]). Importance
    /// sampling (`eha-rare`) sets the values it tilts and leaves the others to
    /// [`Campaign::draw`].
    pub fn scenario_with(&self, run_id: u64, draw: impl Fn(&str, &Dist) -> f64) -> Scenario {
        let s = &self.spec;
        let mut params = self.nominal;
        for (name, dist) in &self.truth {
            *param_mut(&mut params, name) = draw(name, dist);
        }
        let load = AeroLoad {
            k_aero: draw("load.k_aero", &s.load.k_aero.0),
            alpha: draw("load.alpha", &s.load.alpha.0),
            f_0: draw("load.f_0", &s.load.f_0.0),
            v_s: s.load.v_s,
            form: LoadForm::from_name(&s.load.form).expect("validated by `resolve`"),
        };
        let command = SquareWave {
            amplitude: draw("command.amplitude", &s.command.amplitude.0),
            period: draw("command.period", &s.command.period.0),
        };
        let f = &s.fault;
        let kind = match self.sobol_coordinate(run_id, "fault.kind") {
            Some(u) => index_at(u, Some(&self.fault_weights), 4),
            None => pick(
                &mut self.rng(run_id, "fault.kind"),
                Some(&self.fault_weights),
                4,
            ),
        };
        let kind = match KINDS[kind] {
            "jam" => {
                let at_onset = match self.sobol_coordinate(run_id, "fault.jam.lock") {
                    Some(u) => u < f.jam.lock_at_onset,
                    None => self
                        .rng(run_id, "fault.jam.lock")
                        .random_bool(f.jam.lock_at_onset),
                };
                Some(FaultKind::Jam {
                    position: (!at_onset).then(|| draw("fault.jam.position", &f.jam.position.0)),
                    vibration: draw("fault.jam.vibration", &f.jam.vibration.0),
                })
            }
            "friction" => Some(FaultKind::Friction {
                multiplier: draw("fault.friction.multiplier", &f.friction.multiplier.0),
            }),
            "force" => Some(FaultKind::Force {
                force: draw("fault.force.force", &f.force.force.0),
            }),
            _ => None,
        };
        let fault = kind.map(|kind| Fault {
            kind,
            onset: draw("fault.onset_s", &f.onset_s.0),
            duration: draw("fault.duration_s", &f.duration_s.0),
        });
        Scenario {
            plant: self.plant,
            params,
            load,
            command,
            prefilter: Prefilter {
                tau_r: s.command.tau_r,
            },
            fault,
            sigma_y: draw("sensor.sigma_y", &s.sensor.sigma_y.0),
            duration: s.duration_s,
            t_s: s.simulation.t_s,
            integrator: self.integrator,
            noise_seed: self.noise_seed(run_id),
            bounds: self.bounds,
            t_grace: s.decision.t_grace_s,
        }
    }

    /// The quantities a fault-free run draws that are not fixed, as (key, distribution), the
    /// key being what [`Campaign::scenario_with`] passes for it: a truth parameter's name
    /// (`b`), or the file's key for the others (`load.f_0`).
    pub fn fault_free_quantities(&self) -> Vec<(&'static str, &Dist)> {
        let s = &self.spec;
        let truth = self.truth.iter().map(|(name, dist)| (*name, dist));
        let others = [
            ("load.k_aero", &s.load.k_aero.0),
            ("load.alpha", &s.load.alpha.0),
            ("load.f_0", &s.load.f_0.0),
            ("command.amplitude", &s.command.amplitude.0),
            ("command.period", &s.command.period.0),
            ("sensor.sigma_y", &s.sensor.sigma_y.0),
        ];
        truth
            .chain(others)
            .filter(|(_, dist)| !matches!(dist, Dist::Fixed { .. }))
            .collect()
    }

    /// The campaign file's key of a quantity drawn under `key` (as
    /// [`Campaign::fault_free_quantities`] and [`Campaign::scenario_with`] name it): `truth.b`
    /// for a truth parameter's `b`, the key itself for the others (`load.f_0`).
    pub fn file_key(key: &str) -> String {
        if key.contains('.') {
            key.to_owned()
        } else {
            format!("truth.{key}")
        }
    }

    /// The weight of fault-free runs in the fault mix, relative to the mix's total.
    pub fn fault_free_share(&self) -> f64 {
        self.fault_weights[0] / self.fault_weights.iter().sum::<f64>()
    }

    fn rng(&self, run_id: u64, key: &str) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ fnv1a(key));
        rng.set_stream(run_id);
        rng
    }
}

/// What `integrator = "auto"` needs to know of a campaign's box: the plant, and whether
/// Lawson RK4 takes every run's load over the whole box ([`lawson_takes_the_load`]: any
/// `alpha`, either form, a smoothed sign that is not too sharp, and a load in its remainder
/// of at most [`LAWSON_REMAINDER_FORCE`] at the stroke's end, the restoring form with
/// `alpha = 1` at any size).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Reach {
    pub plant: PlantKind,
    pub lawson_load: bool,
}

/// One row of `auto`'s table: a scheme, and the box it was measured to meet the tolerances
/// on (1e-8 m, 1e-4 of the peak pressure, every sample, against a converged solution).
struct AutoRow {
    plant: PlantKind,
    /// Only where Lawson RK4 takes the load.
    lawson_load: bool,
    scheme: Integrator,
}

/// What `auto` picks: the first row whose box holds the campaign's, fastest first. Measured
/// with `cargo run --release -p eha-campaign --example accuracy` (`docs/accuracy.md`, "What
/// `auto` picks"):
/// - Lawson (2 RK4 steps while ringing, midpoint otherwise), the fastest, where it takes the
///   load. The bound on the load in its remainder is what makes it accurate: its position
///   error grows in proportion to `K_aero`, 7.9e-10 m at 500 N/m and 7.7e-9 m at 5 000 N/m
///   with the paper's form in the remainder, where the pressure misses (1.2e-4 of the peak).
///   With `alpha = 1` the linear part carries the load instead: the restoring form's tangent
///   (restoring hinge loads: margin 2.7 on pressure), and eq. 19's with the sign of `v` beyond
///   100 N at the stroke's end (`FullPlant::lawson_tangent`; hinge loads: margin 1.6 on
///   pressure over 16 runs, within the tolerances on 199 of 200 against the compensated
///   reference, the last one a rod at the edge of rest where the problem has no unique
///   solution).
/// - RK4 at 16 substeps: the full plant with any other load (`alpha != 1` or a smoothed sign
///   at hinge sizes, up to 5e4 N/m): position margin 1.5 over 100 hinge-load runs with
///   `alpha` 0.9-1.1.
/// - RK4 at 3 substeps for the reduced plant (non-stiff): position margin 7.2 over 100 runs of
///   the bench box, where 2 substeps leave 1.4; 66 at 4 substeps on hinge loads.
const AUTO: [AutoRow; 3] = [
    AutoRow {
        plant: PlantKind::Full,
        lawson_load: true,
        scheme: Integrator::LAWSON,
    },
    AutoRow {
        plant: PlantKind::Full,
        lawson_load: false,
        scheme: Integrator::RK4,
    },
    AutoRow {
        plant: PlantKind::Reduced,
        lawson_load: false,
        scheme: Integrator::Rk4 { substeps: 3 },
    },
];

/// The scheme `integrator = "auto"` picks for a campaign that reaches `reach` ([`AUTO`]).
pub(crate) fn auto(reach: Reach) -> Integrator {
    AUTO.iter()
        .find(|row| row.plant == reach.plant && (reach.lawson_load || !row.lawson_load))
        .map_or(Integrator::RK4, |row| row.scheme)
}

/// The integrator `simulation.integrator` and `simulation.substeps` ask for, or the key and
/// the reason they cannot be had.
fn integrator(spec: &CampaignSpec, plant: PlantKind) -> Result<Integrator, (&'static str, String)> {
    let sim = &spec.simulation;
    // Lawson RK4 takes the full plant with the paper's load form, in every run.
    let reach = Reach {
        plant,
        lawson_load: lawson_takes_the_load(spec).is_ok(),
    };
    let lawson_applies = plant == PlantKind::Full && reach.lawson_load;
    let (lawson, default) = match sim.integrator.as_str() {
        "auto" => {
            let scheme = auto(reach);
            (matches!(scheme, Integrator::Lawson { .. }), scheme.steps())
        }
        "lawson" if lawson_applies => (true, Integrator::LAWSON.steps()),
        "lawson" => {
            let why = match lawson_takes_the_load(spec) {
                _ if plant != PlantKind::Full => "`simulation.plant = \"reduced\"`".to_string(),
                Err(why) => why,
                Ok(()) => unreachable!("lawson applies"),
            };
            return Err((
                "simulation.integrator",
                format!(
                    "`lawson` takes the full plant with any load but a sharply smoothed sign; \
                     this campaign has {why}: use `integrator = \"rk4\"` (or `auto`)"
                ),
            ));
        }
        "rk4" => (false, Integrator::RK4.steps()),
        other => {
            return Err((
                "simulation.integrator",
                format!("`{other}`: allowed `auto`, `lawson` or `rk4`"),
            ));
        }
    };
    let max = if lawson { 64 } else { 1024 };
    let steps = sim.substeps.unwrap_or(default);
    if !(1..=max).contains(&steps) {
        return Err((
            "simulation.substeps",
            format!(
                "{steps}: allowed 1 to {max} with {}",
                if lawson { "lawson" } else { "rk4" }
            ),
        ));
    }
    Ok(if lawson {
        Integrator::Lawson { steps }
    } else {
        Integrator::Rk4 { substeps: steps }
    })
}

/// Lawson RK4 takes every run's load ([`eha_plant::FullPlant::fits_lawson`]) over the
/// campaign's whole box, or the reason it may not. Two bounds, each taken where the box makes
/// it largest (the largest `K_aero`, the exponent that makes `(L/2)^alpha` largest, the
/// smallest mass): the load its remainder carries at the stroke's end, `K_aero (L/2)^alpha`
/// (none for the restoring form with `alpha = 1`, whose tangent is in the linear part), and a
/// smoothed sign's stiffness `K_aero (L/2)^alpha T_s / (M v_s)`.
fn lawson_takes_the_load(spec: &CampaignSpec) -> Result<(), String> {
    let load = &spec.load;
    let (a_lo, a_hi) = load.alpha.0.support();
    let k_max = load.k_aero.0.max_abs();
    let mut params = Params::default();
    for (name, value) in param_overrides(spec) {
        *param_mut(&mut params, name) = value;
    }
    let half = 0.5 * params.l;
    let reach = k_max * half.powf(a_lo).max(half.powf(a_hi));
    // With `alpha = 1` the linear part carries the restoring load, and an eq. 19 load with
    // the exact sign beyond the bound (`FullPlant::lawson_tangent`): none in the remainder.
    let exact_sign = load.form == "restoring" || load.v_s <= 0.0;
    let linear = exact_sign && (a_lo, a_hi) == (1.0, 1.0);
    if !linear && reach > LAWSON_REMAINDER_FORCE {
        return Err(format!(
            "a load of up to {reach:.0} N at the stroke's end (K_aero (L/2)^alpha) in Lawson \
             RK4's remainder, above the {LAWSON_REMAINDER_FORCE} N it resolves (with \
             `load.alpha = 1` and no `load.v_s` there is none: the linear part carries it)"
        ));
    }
    if load.form == "restoring" || load.v_s <= 0.0 {
        return Ok(());
    }
    let m_min = spec.truth.m.as_ref().map_or(params.m, |d| d.0.support().0);
    let stiffness = reach * spec.simulation.t_s / (m_min * load.v_s);
    if stiffness <= LAWSON_SMOOTH_STIFFNESS {
        Ok(())
    } else {
        Err(format!(
            "`load.v_s = {}` (a smoothed sign): K_aero (L/2)^alpha T_s / (M v_s) reaches \
             {stiffness:.3} in this campaign's box, above the {LAWSON_SMOOTH_STIFFNESS} \
             Lawson RK4 resolves",
            load.v_s
        ))
    }
}

/// FNV-1a: a stable 64-bit hash of a quantity's name (std's hasher may change).
fn fnv1a(key: &str) -> u64 {
    key.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    })
}

fn range_of(name: &str) -> (&'static str, f64, f64) {
    *PARAM_RANGES
        .iter()
        .find(|(n, _, _)| *n == name)
        .expect("every parameter has a range")
}

fn param_mut<'a>(p: &'a mut Params, name: &str) -> &'a mut f64 {
    match name {
        "r" => &mut p.r,
        "k_i" => &mut p.k_i,
        "k_emf" => &mut p.k_emf,
        "d" => &mut p.d,
        "m" => &mut p.m,
        "s" => &mut p.s,
        "f_v" => &mut p.f_v,
        "k_dp" => &mut p.k_dp,
        "k_p" => &mut p.k_p,
        "k_d" => &mut p.k_d,
        "l_m" => &mut p.l_m,
        "b" => &mut p.b,
        "v_0" => &mut p.v_0,
        "l" => &mut p.l,
        "j" => &mut p.j,
        "k_l" => &mut p.k_l,
        _ => unreachable!("unknown parameter {name}"),
    }
}

fn param_overrides(spec: &CampaignSpec) -> Vec<(&'static str, f64)> {
    let n = &spec.nominal;
    [
        ("r", n.r),
        ("k_i", n.k_i),
        ("k_emf", n.k_emf),
        ("d", n.d),
        ("m", n.m),
        ("s", n.s),
        ("f_v", n.f_v),
        ("k_dp", n.k_dp),
        ("k_p", n.k_p),
        ("k_d", n.k_d),
        ("l_m", n.l_m),
        ("b", n.b),
        ("v_0", n.v_0),
        ("l", n.l),
        ("j", n.j),
        ("k_l", n.k_l),
    ]
    .into_iter()
    .filter_map(|(k, v)| v.map(|v| (k, v)))
    .collect()
}

fn truth_dists(spec: &CampaignSpec) -> Vec<(&'static str, Dist)> {
    let t = &spec.truth;
    [
        ("r", &t.r),
        ("k_i", &t.k_i),
        ("k_emf", &t.k_emf),
        ("d", &t.d),
        ("m", &t.m),
        ("s", &t.s),
        ("f_v", &t.f_v),
        ("k_dp", &t.k_dp),
        ("b", &t.b),
        ("v_0", &t.v_0),
        ("j", &t.j),
        ("k_l", &t.k_l),
    ]
    .into_iter()
    .filter_map(|(k, v)| v.as_ref().map(|p| (k, p.0.clone())))
    .collect()
}

/// The first value of `values` that an earlier one equals.
fn repeated<T: Copy>(values: &[T], same: impl Fn(T, T) -> bool) -> Option<T> {
    values
        .iter()
        .enumerate()
        .find(|&(i, &v)| values[..i].iter().any(|&w| same(v, w)))
        .map(|(_, &v)| v)
}

#[cfg(test)]
#[path = "campaign_tests.rs"]
mod tests;
