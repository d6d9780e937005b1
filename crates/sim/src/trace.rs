//! The time history of one run, one entry per sample, for `trace.parquet` and the plots.

use crate::detectors::DetectorName;

/// One sample of a run, as the run loop hands it to the trace.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    pub t: f64,
    pub x_c: f64,
    pub x_r: f64,
    pub x: f64,
    pub v: f64,
    pub p: Option<f64>,
    pub y: f64,
    pub f_aero: f64,
    pub bound: f64,
    /// One estimate per detector, in the trace's detector order.
    pub f_hat: &'a [f64],
    /// One decision per detector at the grid's first point.
    pub alarm: &'a [bool],
    pub jammed: bool,
    pub fault_active: bool,
}

/// Column-wise time history. Units: s, m, m/s, Pa, N.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    pub detectors: Vec<DetectorName>,
    /// Sample time `t_k`, s.
    pub t: Vec<f64>,
    /// Raw command `x_c`, m.
    pub x_c: Vec<f64>,
    /// Prefiltered reference `x_r` (the detectors' `u`), m.
    pub x_r: Vec<f64>,
    /// True rod position `x`, m.
    pub x: Vec<f64>,
    /// True rod velocity `v`, m/s.
    pub v: Vec<f64>,
    /// Chamber pressure difference `p`, Pa; `None` for the reduced plant.
    pub p: Vec<Option<f64>>,
    /// Measured position `y`, m.
    pub y: Vec<f64>,
    /// True aerodynamic load `F_aero`, N.
    pub f_aero: Vec<f64>,
    /// Decision bound `K_MAX |y| + F_0MAX`, N.
    pub bound: Vec<f64>,
    /// Load estimate per detector (outer index as `detectors`), N.
    pub f_hat: Vec<Vec<f64>>,
    /// Decision per detector at the grid's first threshold.
    pub alarm: Vec<Vec<bool>>,
    /// The rod is locked by a jam.
    pub jammed: Vec<bool>,
    /// Any fault is engaged.
    pub fault_active: Vec<bool>,
}

impl Trace {
    /// Empty the trace for a run with these detectors, reserving `samples` entries.
    pub fn reset(&mut self, detectors: &[DetectorName], samples: usize) {
        *self = Trace {
            detectors: detectors.to_vec(),
            ..Trace::default()
        };
        for col in [
            &mut self.t,
            &mut self.x_c,
            &mut self.x_r,
            &mut self.x,
            &mut self.v,
            &mut self.y,
            &mut self.f_aero,
            &mut self.bound,
        ] {
            col.reserve(samples);
        }
        self.f_hat = detectors
            .iter()
            .map(|_| Vec::with_capacity(samples))
            .collect();
        self.alarm = detectors
            .iter()
            .map(|_| Vec::with_capacity(samples))
            .collect();
    }

    /// Append one sample.
    pub fn push(&mut self, s: Sample<'_>) {
        self.t.push(s.t);
        self.x_c.push(s.x_c);
        self.x_r.push(s.x_r);
        self.x.push(s.x);
        self.v.push(s.v);
        self.p.push(s.p);
        self.y.push(s.y);
        self.f_aero.push(s.f_aero);
        self.bound.push(s.bound);
        for (col, &f) in self.f_hat.iter_mut().zip(s.f_hat) {
            col.push(f);
        }
        for (col, &a) in self.alarm.iter_mut().zip(s.alarm) {
            col.push(a);
        }
        self.jammed.push(s.jammed);
        self.fault_active.push(s.fault_active);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when the trace holds no sample.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The estimates of one detector.
    pub fn estimates(&self, id: &str) -> Option<&[f64]> {
        let i = self.detectors.iter().position(|d| d == id)?;
        Some(&self.f_hat[i])
    }

    /// The decisions of one detector.
    pub fn alarms(&self, id: &str) -> Option<&[bool]> {
        let i = self.detectors.iter().position(|d| d == id)?;
        Some(&self.alarm[i])
    }
}
