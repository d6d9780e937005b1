//! Fault kinds and their timeline (spec section 5).

/// What goes wrong.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultKind {
    /// The rod locks: at its position at the onset time (`position: None`) or at the first
    /// instant after onset at which it reaches `position` (m). While jammed the measured
    /// position vibrates uniformly in `[-vibration, vibration]` (m) around the lock.
    Jam {
        position: Option<f64>,
        vibration: f64,
    },
    /// Viscous friction becomes `multiplier * F_V` (`multiplier > 1`).
    Friction { multiplier: f64 },
    /// An extra load `force` (N) on the rod, with the sign convention of `F_aero`: positive
    /// opposes extension. (**Assumed** convention, so that the detectors' load estimate reads
    /// `F_aero + force`.)
    Force { force: f64 },
}

impl FaultKind {
    /// Short name used in results: `jam`, `friction`, `force`.
    pub fn name(&self) -> &'static str {
        match self {
            FaultKind::Jam { .. } => "jam",
            FaultKind::Friction { .. } => "friction",
            FaultKind::Force { .. } => "force",
        }
    }
}

/// As a user reads it: `jam at onset, vibration 15 mm`, `jam at x = 0.05 m, no vibration`,
/// `viscous friction x 12.5`, `extra load 500 N`.
impl std::fmt::Display for FaultKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            FaultKind::Jam {
                position,
                vibration,
            } => {
                match position {
                    None => f.write_str("jam at onset")?,
                    Some(x) => write!(f, "jam at x = {} m", plain(x))?,
                }
                if vibration > 0.0 {
                    write!(f, ", vibration {} mm", plain(vibration * 1e3))
                } else {
                    f.write_str(", no vibration")
                }
            }
            FaultKind::Friction { multiplier } => {
                write!(f, "viscous friction x {}", plain(multiplier))
            }
            FaultKind::Force { force } => write!(f, "extra load {} N", plain(force)),
        }
    }
}

/// `jam at onset, vibration 15 mm, from 20 s for 10 s`; a fault never released ends in
/// `from 20 s, never released`.
impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}, from {} s", self.kind, plain(self.onset))?;
        if self.duration.is_finite() {
            write!(f, " for {} s", plain(self.duration))
        } else {
            f.write_str(", never released")
        }
    }
}

/// `value` to 3 decimals without trailing zeros: `15`, `0.05`, `12.5`.
fn plain(value: f64) -> String {
    let text = format!("{value:.3}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" { "0" } else { text }.to_owned()
}

/// A fault with its onset and duration; release time is `onset + duration` (the fault may
/// outlast the run).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    /// Onset time, s.
    pub onset: f64,
    /// Duration, s (`f64::INFINITY` for a fault that is never released).
    pub duration: f64,
}

impl Fault {
    /// Release time `onset + duration`, s.
    pub fn release(&self) -> f64 {
        self.onset + self.duration
    }
}

/// What the fault does to the plant right now, constant over one integration step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Effect {
    /// The rod is locked: `x' = 0`, `v = 0`.
    pub locked: bool,
    /// Multiplier on the viscous friction `F_V`.
    pub friction: f64,
    /// Extra load in N, sign convention of `F_aero`.
    pub load: f64,
}

impl Effect {
    /// No fault engaged.
    pub const NONE: Self = Self {
        locked: false,
        friction: 1.0,
        load: 0.0,
    };

    /// This effect with the rod also held where `held` (at rest under the load: `x` and `v`
    /// fixed as under a jam).
    pub fn held_if(self, held: bool) -> Self {
        Self {
            locked: self.locked | held,
            ..self
        }
    }
}

/// Where a fault is in its life during a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    /// Before onset, or after onset while waiting for the rod to reach a jam position.
    Pending,
    /// Engaged at `since` (s); for a jam, locked at `at` (m).
    Engaged { since: f64, at: f64 },
    /// Released at `at` (s), after engaging at `since` (s).
    Released { since: f64, at: f64 },
    /// Released before it ever engaged (the rod never reached the jam position).
    Missed,
}

#[cfg(test)]
mod display_tests {
    use super::*;

    #[test]
    fn faults_read_as_a_user_writes_them() {
        let jam = Fault {
            kind: FaultKind::Jam {
                position: None,
                vibration: 0.015,
            },
            onset: 20.0,
            duration: 10.0,
        };
        assert_eq!(
            jam.to_string(),
            "jam at onset, vibration 15 mm, from 20 s for 10 s"
        );
        let at = FaultKind::Jam {
            position: Some(0.0734),
            vibration: 0.0,
        };
        assert_eq!(at.to_string(), "jam at x = 0.073 m, no vibration");
        let friction = Fault {
            kind: FaultKind::Friction { multiplier: 12.5 },
            onset: 5.25,
            duration: f64::INFINITY,
        };
        assert_eq!(
            friction.to_string(),
            "viscous friction x 12.5, from 5.25 s, never released"
        );
        assert_eq!(
            FaultKind::Force { force: -500.0 }.to_string(),
            "extra load -500 N"
        );
    }
}
