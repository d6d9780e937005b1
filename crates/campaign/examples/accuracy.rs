//! The integrator's accuracy over a campaign's own runs, not only the eleven reference runs of
//! the plant's tests: each run's truth (faults and events included) under one or more schemes
//! against a converged solution, with the issue's tolerances (rod position within 1e-8 m,
//! pressure within 1e-4 of its peak, at every sample). Full and reduced plant alike.
//!
//! ```sh
//! cargo run --release -p eha-campaign --example accuracy -- CAMPAIGN.toml \
//!     [--runs N] [--first F] [--schemes auto,rk4:16,lawson:2] [--reference 256] [--check 512]
//! ```
//!
//! Defaults: 40 runs from run 0, the scheme the campaign resolves to (`auto` names it), the
//! reference RK4 at 256 substeps, itself checked against RK4 at 512: a reference is only a
//! reference where it is converged, so the first line says how far the two are apart, as a
//! fraction of each tolerance (`--check 0` skips it). For each scheme it prints the worst
//! position and pressure error with their run and time, the margins (tolerance / error),
//! the runs over half a tolerance and over a tolerance, and the ids of the runs over.
//! Successive `rk4:N` schemes with doubling `N` also print the observed order
//! (`log2` of the ratio of their worst errors). `--compensated` keeps the reference's (and the
//! check's) rod position as a compensated sum (`ClosedLoop::with_compensated_position`, full
//! plant): the reference where a rod creeps at the edge of rest, where a plain sum's `v`
//! stops at a floor that grows as the step shrinks (`docs/accuracy.md`, "Hinge loads over 200
//! runs").

use std::path::Path;

use eha_campaign::Campaign;
use eha_plant::reference_runs::{
    Errors, POSITION_TOLERANCE, PRESSURE_TOLERANCE, Trajectory, compensated_trajectory, errors,
    integrated,
};
use eha_plant::{FullPlant, Integrator, LaneRun};
use eha_sim::{PlantKind, Scenario};
use rayon::prelude::*;

/// What a scheme on the command line names.
#[derive(Clone, Copy, Debug)]
enum Scheme {
    /// The campaign's own integrator for each run.
    Auto,
    Given(Integrator),
}

impl Scheme {
    fn parse(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(Self::Auto);
        }
        let (name, n) = s
            .split_once(':')
            .ok_or(format!("`{s}`: a scheme is auto, rk4:N or lawson:N"))?;
        let n: u32 = n.parse().map_err(|_| format!("`{s}`: N is a count"))?;
        match name {
            "rk4" => Ok(Self::Given(Integrator::Rk4 { substeps: n })),
            "lawson" => Ok(Self::Given(Integrator::Lawson { steps: n })),
            _ => Err(format!("`{s}`: a scheme is auto, rk4:N or lawson:N")),
        }
    }

    fn for_run(self, s: &Scenario) -> Integrator {
        match self {
            Self::Auto => s.integrator,
            Self::Given(i) => i,
        }
    }
}

/// Run `s` under `integrator`, or why not (a divergence, or Lawson on a plant it does not take).
/// The reference: RK4 at `substeps`, with a compensated position if asked (full plant).
fn reference_of(s: &Scenario, substeps: u32, compensated: bool) -> Result<Trajectory, String> {
    if !compensated || s.plant == PlantKind::Reduced {
        return simulate(s, Integrator::Rk4 { substeps });
    }
    let run = LaneRun {
        plant: FullPlant::new(s.params, s.load),
        command: s.command,
        prefilter: s.prefilter,
        fault: s.fault,
    };
    compensated_trajectory(&run, s.t_s, substeps, s.samples() as usize).map_err(|d| d.to_string())
}

fn simulate(s: &Scenario, integrator: Integrator) -> Result<Trajectory, String> {
    let run = LaneRun {
        plant: FullPlant::new(s.params, s.load),
        command: s.command,
        prefilter: s.prefilter,
        fault: s.fault,
    };
    let reduced = s.plant == PlantKind::Reduced;
    integrated(&run, reduced, integrator, s.t_s, s.samples() as usize)
}

/// The worst errors of a set of runs.
struct Worst {
    dx: (f64, u64, usize),
    dp: (f64, u64, usize),
    half: (usize, usize),
    over: Vec<u64>,
    skipped: usize,
}

impl Worst {
    fn of(results: &[(u64, Result<Errors, String>)]) -> Self {
        let mut w = Self {
            dx: (0.0, 0, 0),
            dp: (0.0, 0, 0),
            half: (0, 0),
            over: Vec::new(),
            skipped: 0,
        };
        for (id, e) in results {
            let Ok(e) = e else {
                w.skipped += 1;
                continue;
            };
            if e.dx > w.dx.0 {
                w.dx = (e.dx, *id, e.dx_at);
            }
            if e.dp > w.dp.0 {
                w.dp = (e.dp, *id, e.dp_at);
            }
            w.half.0 += usize::from(e.dx > 0.5 * POSITION_TOLERANCE);
            w.half.1 += usize::from(e.dp > 0.5 * PRESSURE_TOLERANCE);
            if !e.meet_tolerances() {
                w.over.push(*id);
            }
        }
        w
    }

    fn print(&self, label: &str, t_s: f64) {
        let time = |k: usize| (k + 1) as f64 * t_s;
        let margin = |tol: f64, e: f64| if e > 0.0 { tol / e } else { f64::INFINITY };
        println!(
            "{label:14} x {:9.2e} m (run {:5}, t {:7.3} s) margin {:8.1} | p/peak {:9.2e} (run {:5}, \
             t {:7.3} s) margin {:8.1} | over half: {}, {} | over: {}{}",
            self.dx.0,
            self.dx.1,
            time(self.dx.2),
            margin(POSITION_TOLERANCE, self.dx.0),
            self.dp.0,
            self.dp.1,
            time(self.dp.2),
            margin(PRESSURE_TOLERANCE, self.dp.0),
            self.half.0,
            self.half.1,
            self.over.len(),
            if self.skipped > 0 {
                format!(" ({} runs not taken)", self.skipped)
            } else {
                String::new()
            }
        );
        if !self.over.is_empty() {
            println!("{:14} runs over a tolerance: {:?}", "", self.over);
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().ok_or(
        "usage: accuracy CAMPAIGN.toml [--runs N] [--first F] [--schemes auto,rk4:16,...] \
         [--reference N] [--check M] [--compensated]",
    )?;
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(String::as_str)
    };
    let runs: u64 = flag("--runs").map_or(Ok(40), str::parse)?;
    let first: u64 = flag("--first").map_or(Ok(0), str::parse)?;
    let reference: u32 = flag("--reference").map_or(Ok(256), str::parse)?;
    let check: u32 = flag("--check").map_or(Ok(512), str::parse)?;
    let compensated = args.iter().any(|a| a == "--compensated");
    let schemes: Vec<Scheme> = flag("--schemes")
        .unwrap_or("auto")
        .split(',')
        .map(Scheme::parse)
        .collect::<Result<_, _>>()?;
    let campaign = Campaign::load(Path::new(path))?;
    let ids: Vec<u64> = (first..first + runs).collect();
    // Per run: the reference's own error (against the check) and each scheme's.
    type PerRun = (u64, Result<Errors, String>, Vec<Result<Errors, String>>);
    let per_run: Vec<PerRun> = ids
        .par_iter()
        .map(|&id| {
            let s = campaign.scenario(id);
            let fine = match reference_of(&s, reference, compensated) {
                Ok(fine) => fine,
                Err(why) => {
                    let why = format!("reference: {why}");
                    return (id, Err(why.clone()), vec![Err(why); schemes.len()]);
                }
            };
            let own = if check > 0 {
                reference_of(&s, check, compensated).map(|c| errors(&fine, &c))
            } else {
                Err("not checked".into())
            };
            let each = schemes
                .iter()
                .map(|scheme| simulate(&s, scheme.for_run(&s)).map(|t| errors(&t, &fine)))
                .collect();
            (id, own, each)
        })
        .collect();
    let s0 = campaign.scenario(first);
    println!(
        "{} runs of {path} (ids {first}..{}), {:?} plant, against RK4 at {reference} substeps{}",
        ids.len(),
        first + runs,
        s0.plant,
        if compensated {
            ", position compensated"
        } else {
            ""
        }
    );
    if check > 0 {
        let own: Vec<_> = per_run.iter().map(|(id, e, _)| (*id, e.clone())).collect();
        Worst::of(&own).print(&format!("ref {reference}/{check}"), s0.t_s);
    }
    let mut previous: Option<(u32, f64, f64)> = None;
    for (j, scheme) in schemes.iter().enumerate() {
        let set: Vec<_> = per_run
            .iter()
            .map(|(id, _, each)| (*id, each[j].clone()))
            .collect();
        let label = match scheme {
            Scheme::Auto => format!("auto {}:{}", s0.integrator.name(), s0.integrator.steps()),
            Scheme::Given(i) => format!("{}:{}", i.name(), i.steps()),
        };
        let worst = Worst::of(&set);
        worst.print(&label, s0.t_s);
        if let Scheme::Given(Integrator::Rk4 { substeps }) = scheme {
            if let Some((n, dx, dp)) = previous
                && *substeps == 2 * n
            {
                println!(
                    "{:14} observed order from rk4:{n}: x {:.2}, p {:.2}",
                    "",
                    (dx / worst.dx.0).log2(),
                    (dp / worst.dp.0).log2()
                );
            }
            previous = Some((*substeps, worst.dx.0, worst.dp.0));
        } else {
            previous = None;
        }
    }
    Ok(())
}
