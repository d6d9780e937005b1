//! The search: particle swarm optimisation over the unit box, from argmin
//! ([`argmin::solver::particleswarm::ParticleSwarm`], SPSO 2011's weights, positions clamped
//! to the box), and plain random search over the same box as its yardstick.
//!
//! argmin asks for a whole swarm's costs at once (`bulk_cost`), so a generation is one call of
//! [`Objective::evaluate`]: one batch through the SIMD lanes. Every evaluation is recorded in
//! the order it was asked for; the swarm's random numbers come from a Xoshiro256++ generator
//! seeded from the settings, so a search is a function of (objective, settings) only, and of
//! no thread count (the objective's own parallelism keeps its order).

use std::borrow::Borrow;
use std::sync::Mutex;

use argmin::core::{CostFunction, Error as ArgminError, Executor, State};
use argmin::solver::particleswarm::ParticleSwarm;
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};

use crate::{Objective, WorstError};

/// How a search spends its evaluations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Most evaluations of the objective; the swarm uses the largest multiple of `particles`
    /// not above it.
    pub evaluations: u64,
    /// Particles of the swarm: evaluations per generation.
    pub particles: usize,
    /// Seed of the swarm's (or the random search's) generator.
    pub seed: u64,
}

impl Default for Settings {
    /// 40 particles, SPSO 2011's recommendation, for 2 000 evaluations (50 generations).
    fn default() -> Self {
        Self {
            evaluations: 2000,
            particles: 40,
            seed: 0,
        }
    }
}

impl Settings {
    /// Refuse settings that cannot run, naming the option.
    pub fn check(&self) -> Result<(), WorstError> {
        if self.particles < 2 {
            return Err(WorstError::Settings(format!(
                "--particles {}: a swarm needs at least 2",
                self.particles
            )));
        }
        if self.evaluations < self.particles as u64 {
            return Err(WorstError::Settings(format!(
                "--evaluations {}: fewer than one generation of --particles {}",
                self.evaluations, self.particles
            )));
        }
        Ok(())
    }
}

/// One evaluation of the objective.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation<X> {
    /// 0, 1, ...: the order of evaluation.
    pub index: u64,
    /// The swarm's generation (0: its initial positions); 0 throughout a random search.
    pub generation: u32,
    /// The point of the unit box.
    pub point: Vec<f64>,
    /// The objective's value there (the search maximises it).
    pub value: f64,
    pub facts: X,
}

/// Every evaluation of a search, and which one is the worst case.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome<X> {
    pub history: Vec<Evaluation<X>>,
    /// Index into `history` of the largest value (the first of equal ones).
    pub best: usize,
}

impl<X> Outcome<X> {
    fn of(history: Vec<Evaluation<X>>) -> Self {
        let mut best = 0;
        for (i, e) in history.iter().enumerate() {
            if e.value > history[best].value {
                best = i;
            }
        }
        Self { history, best }
    }

    pub fn worst(&self) -> &Evaluation<X> {
        &self.history[self.best]
    }
}

/// The objective as argmin's cost (its negative: argmin minimises), recording every call.
struct Recorder<'a, O: Objective> {
    objective: &'a O,
    history: Mutex<Vec<Evaluation<O::Facts>>>,
    generation: Mutex<u32>,
}

impl<O: Objective> CostFunction for Recorder<'_, O> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, param: &Vec<f64>) -> Result<f64, ArgminError> {
        Ok(self.bulk_cost(std::slice::from_ref(param))?[0])
    }

    fn bulk_cost<P: Borrow<Vec<f64>>>(&self, params: &[P]) -> Result<Vec<f64>, ArgminError> {
        let points: Vec<Vec<f64>> = params.iter().map(|p| p.borrow().clone()).collect();
        let scored = self.objective.evaluate(&points);
        let mut history = self.history.lock().expect("not poisoned");
        let mut generation = self.generation.lock().expect("not poisoned");
        let costs = scored
            .iter()
            .map(|(v, _)| if v.is_nan() { f64::INFINITY } else { -v })
            .collect();
        for (point, (value, facts)) in points.into_iter().zip(scored) {
            let index = history.len() as u64;
            history.push(Evaluation {
                index,
                generation: *generation,
                point,
                value,
                facts,
            });
        }
        *generation += 1;
        Ok(costs)
    }
}

/// Search the unit box for the largest value of `objective` with a particle swarm.
pub fn search<O: Objective>(
    objective: &O,
    settings: &Settings,
) -> Result<Outcome<O::Facts>, WorstError> {
    settings.check()?;
    let dim = objective.dim();
    if dim == 0 {
        return Err(WorstError::Settings(
            "the box has no coordinate: every quantity is fixed, there is nothing to search".into(),
        ));
    }
    let generations = settings.evaluations / settings.particles as u64;
    let recorder = Recorder {
        objective,
        history: Mutex::new(Vec::new()),
        generation: Mutex::new(0),
    };
    let swarm = ParticleSwarm::new((vec![0.0; dim], vec![1.0; dim]), settings.particles)
        .with_rng_generator(Xoshiro256PlusPlus::seed_from_u64(settings.seed));
    Executor::new(recorder, swarm)
        .configure(|state| state.max_iters(generations - 1))
        .timer(false)
        .run()
        .map_err(|e| WorstError::Optimiser(e.to_string()))
        .map(|result| {
            debug_assert!(result.state().get_iter() < generations);
            let recorder = result
                .problem
                .problem
                .expect("argmin hands the problem back");
            Outcome::of(recorder.history.into_inner().expect("not poisoned"))
        })
}

/// `evaluations` points drawn uniformly from the unit box (Xoshiro256++ from `seed`), all
/// evaluated: the yardstick a search must beat.
pub fn random_search<O: Objective>(
    objective: &O,
    evaluations: u64,
    seed: u64,
) -> Result<Outcome<O::Facts>, WorstError> {
    if evaluations == 0 {
        return Err(WorstError::Settings(
            "--random 0: give at least one evaluation".into(),
        ));
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let dim = objective.dim();
    let points: Vec<Vec<f64>> = (0..evaluations)
        .map(|_| (0..dim).map(|_| unit(&mut rng)).collect())
        .collect();
    let scored = objective.evaluate(&points);
    let history = points
        .into_iter()
        .zip(scored)
        .enumerate()
        .map(|(i, (point, (value, facts)))| Evaluation {
            index: i as u64,
            generation: 0,
            point,
            value,
            facts,
        })
        .collect();
    Ok(Outcome::of(history))
}

/// A uniform double in `[0, 1)` from the top 53 bits.
fn unit(rng: &mut impl RngCore) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planted optimum of value 1 at `at`: a broad hill (width 0.3) that leads to it, with a
    /// narrow peak (width 0.05) on top, and a decoy hill of height 0.6 elsewhere.
    struct Planted {
        at: Vec<f64>,
        decoy: Vec<f64>,
    }

    fn bump(p: &[f64], at: &[f64], width: f64) -> f64 {
        let d2: f64 = p.iter().zip(at).map(|(x, a)| (x - a) * (x - a)).sum();
        (-d2 / (2.0 * width * width)).exp()
    }

    impl Objective for Planted {
        type Facts = ();
        fn dim(&self) -> usize {
            self.at.len()
        }
        fn evaluate(&self, points: &[Vec<f64>]) -> Vec<(f64, ())> {
            points
                .iter()
                .map(|p| {
                    let main = 0.7 * bump(p, &self.at, 0.3) + 0.3 * bump(p, &self.at, 0.05);
                    (main.max(0.6 * bump(p, &self.decoy, 0.15)), ())
                })
                .collect()
        }
    }

    /// The bench box has 10 coordinates: the planted problems have as many.
    const DIM: usize = 10;

    fn interior() -> Planted {
        Planted {
            at: (0..DIM).map(|i| 0.15 + 0.07 * i as f64).collect(),
            decoy: vec![0.9; DIM],
        }
    }

    #[test]
    fn the_swarm_finds_a_planted_interior_optimum_within_2000_evaluations() {
        // argmin's swarm clamps particles to the box and keeps their velocity: a coordinate
        // whose best lies on a face can stay there (README, `worst-case`). Measured
        // over seeds 0-5 with the default settings: 4 of 6 find the peak, the others keep one
        // coordinate on a face. The test holds the search to that.
        let problem = interior();
        let mut found = Vec::new();
        for seed in 0..6 {
            let outcome = search(
                &problem,
                &Settings {
                    seed,
                    ..Settings::default()
                },
            )
            .unwrap();
            assert!(
                outcome
                    .history
                    .iter()
                    .all(|e| e.point.iter().all(|u| (0.0..=1.0).contains(u))),
                "seed {seed} left the box"
            );
            let worst = outcome.worst();
            let near = worst
                .point
                .iter()
                .zip(&problem.at)
                .all(|(x, a)| (x - a).abs() < 0.01);
            if worst.value > 0.99 && near {
                found.push(seed);
            }
        }
        assert!(found.len() >= 4, "found by seeds {found:?} only");
    }

    #[test]
    fn the_swarm_finds_a_corner_exactly_and_never_leaves_the_box() {
        // The optimum lies outside the box beyond a corner: the best point of the box is the
        // corner itself, reached only by a swarm that clamps to the box.
        let corner: Vec<f64> = (0..DIM).map(|i| (i % 2) as f64).collect();
        let beyond: Vec<f64> = corner
            .iter()
            .map(|c| if *c > 0.5 { 1.1 } else { -0.1 })
            .collect();
        let problem = Planted {
            at: beyond,
            decoy: vec![f64::INFINITY; DIM],
        };
        let outcome = search(&problem, &Settings::default()).unwrap();
        assert_eq!(outcome.history.len(), 2000);
        for e in &outcome.history {
            assert!(e.point.iter().all(|u| (0.0..=1.0).contains(u)), "{e:?}");
        }
        assert_eq!(
            outcome.worst().point,
            corner,
            "clamped onto the corner exactly"
        );
    }

    #[test]
    fn a_search_is_a_function_of_its_seed_and_beats_random_search() {
        let problem = interior();
        let settings = Settings {
            evaluations: 1000,
            particles: 25,
            seed: 7,
        };
        let a = search(&problem, &settings).unwrap();
        let b = search(&problem, &settings).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.history.last().unwrap().generation, 39);
        let other = search(
            &problem,
            &Settings {
                seed: 8,
                ..settings
            },
        )
        .unwrap();
        assert_ne!(a.history, other.history);
        // Random search of 10 000 points does not find the peak of 10 dimensions.
        let random = random_search(&problem, 10_000, 7).unwrap();
        assert!(random.worst().value < a.worst().value);
        assert!(
            random
                .history
                .iter()
                .all(|e| e.point.iter().all(|u| (0.0..1.0).contains(u)))
        );
    }

    #[test]
    fn impossible_settings_are_refused_by_name() {
        let problem = interior();
        let few = Settings {
            evaluations: 10,
            particles: 40,
            seed: 0,
        };
        let err = search(&problem, &few).unwrap_err().to_string();
        assert!(err.contains("--evaluations 10"), "{err}");
        let one = Settings {
            particles: 1,
            ..Settings::default()
        };
        assert!(
            search(&problem, &one)
                .unwrap_err()
                .to_string()
                .contains("--particles 1")
        );
        assert!(
            random_search(&problem, 0, 1)
                .unwrap_err()
                .to_string()
                .contains("--random 0")
        );
    }
}
