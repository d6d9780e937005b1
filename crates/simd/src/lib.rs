//! The instruction sets the lane code of the harness is compiled for, and the one way to run
//! code compiled for each ([`Isa::run`]).
//!
//! The lanes (the plant's `FullLanes`, the simulation's noise, detectors and scoring) are plain
//! loops over arrays, written so that the compiler turns them into vector instructions. Which
//! instructions it may use is fixed per function (`#[target_feature]`), so the same loops are
//! compiled several times, for AVX-512, for AVX2 and for the portable x86-64 baseline, and the
//! widest the machine runs is chosen at run time: no `-C target-cpu` is needed, and one binary
//! runs everywhere.
//!
//! A [`Kernel`] is the code to compile for each: a value holding what the code works on, whose
//! [`Kernel::run`] is `#[inline(always)]`, so that it is compiled into each of [`Here::run`]'s
//! versions with that version's instructions. A [`Here`] is an instruction set checked to run
//! on this machine: lane types keep one, so that dispatching costs a match, not a check. The instruction set is an argument, not only
//! detected, so that tests can run every one this machine has ([`Isa::all_here`]) and check
//! that they give the same results bit for bit: they do when the code does the same operations
//! in the same order, since Rust neither reassociates nor contracts `a * b + c` by itself and
//! `f64::mul_add` is one correct rounding whether it becomes an instruction or a library call.
//!
//! Why not the `multiversion` crate: it picks the version by detection alone, with no way for a
//! test to ask for a given one; and the kernels here are methods of generic lane types, which
//! a trait carries without a macro.
//!
//! ```
//! use eha_simd::{Here, Isa, Kernel};
//!
//! /// The sum of squares of a slice, with fused multiply-adds.
//! struct SumSquares<'a>(&'a [f64]);
//!
//! impl Kernel for SumSquares<'_> {
//!     type Output = f64;
//!     #[inline(always)]
//!     fn run(self, _: Here) -> f64 {
//!         self.0.iter().fold(0.0, |s, x| x.mul_add(*x, s))
//!     }
//! }
//!
//! let xs: Vec<f64> = (0..1000).map(|i| 1.0 / f64::from(i + 1)).collect();
//! let sums: Vec<u64> = Isa::all_here()
//!     .into_iter()
//!     .map(|isa| isa.run(SumSquares(&xs)).to_bits())
//!     .collect();
//! assert!(sums.iter().all(|&s| s == sums[0]), "every instruction set, the same bits");
//! ```

pub mod math;

/// An instruction set the lanes are compiled for. All give the same results; `Portable` is
/// the plain build, whose `f64::mul_add` may be a library call (slow, and as exact).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Isa {
    /// AVX-512 (F, DQ, VL) with AVX2 and FMA.
    Avx512,
    /// AVX2 with FMA.
    Avx2,
    /// The target's baseline (SSE2 on x86-64).
    Portable,
}

/// The environment variable that caps the instruction set [`Isa::detect`] picks:
/// `avx512`, `avx2` or `portable`. For checking that results do not depend on it, and for
/// tools that decode only some instructions (valgrind knows neither AVX-512 nor every AVX2
/// form the compiler emits; under `portable` it counts the lanes' instructions).
pub const ISA_VARIABLE: &str = "EHA_MC_ISA";

impl Isa {
    /// The widest this machine runs, at most [`ISA_VARIABLE`]'s if that is set to one this
    /// machine runs ([`Isa::from_env`] tells the other cases; a program checks it first).
    pub fn detect() -> Self {
        // Read once: lane types are built per batch of runs.
        static DETECTED: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *DETECTED.get_or_init(|| {
            let cap = Isa::from_env().ok().flatten().unwrap_or(Isa::Avx512);
            [Isa::Avx512, Isa::Avx2, Isa::Portable]
                .into_iter()
                .find(|isa| isa.width() <= cap.width() && isa.runs_here())
                .unwrap_or(Isa::Portable)
        })
    }

    /// The instruction set [`ISA_VARIABLE`] names, if it is set; an error naming the
    /// variable for a value that is not one, or one this machine does not run.
    pub fn from_env() -> Result<Option<Self>, String> {
        let Some(value) = std::env::var_os(ISA_VARIABLE) else {
            return Ok(None);
        };
        let isa = value.to_str().and_then(Isa::parse).ok_or_else(|| {
            format!(
                "{ISA_VARIABLE} = {value:?} is not an instruction set: give avx512, avx2 or \
                     portable (or unset it for the widest this machine runs)"
            )
        })?;
        if !isa.runs_here() {
            return Err(format!(
                "{ISA_VARIABLE} = {value:?}, but this machine does not run {isa:?}"
            ));
        }
        Ok(Some(isa))
    }

    /// `avx512`, `avx2` or `portable` (any case).
    pub fn parse(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "avx512" => Some(Isa::Avx512),
            "avx2" => Some(Isa::Avx2),
            "portable" => Some(Isa::Portable),
            _ => None,
        }
    }

    /// An order of the instruction sets, each running the narrower ones' code.
    fn width(self) -> u8 {
        match self {
            Isa::Portable => 0,
            Isa::Avx2 => 1,
            Isa::Avx512 => 2,
        }
    }

    /// This machine runs code compiled for `self`.
    #[inline]
    pub fn runs_here(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                use std::arch::is_x86_feature_detected as has;
                has!("fma") && has!("avx2")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                use std::arch::is_x86_feature_detected as has;
                has!("fma")
                    && has!("avx2")
                    && has!("avx512f")
                    && has!("avx512dq")
                    && has!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Every instruction set this machine runs, the portable one first: what tests of code
    /// compiled per instruction set go through.
    pub fn all_here() -> Vec<Self> {
        [Isa::Portable, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|isa| isa.runs_here())
            .collect()
    }

    /// Run `kernel` compiled for `self` ([`Here::run`]).
    ///
    /// # Panics
    ///
    /// If this machine does not run `self`.
    #[inline(always)]
    pub fn run<K: Kernel>(self, kernel: K) -> K::Output {
        match Here::new(self) {
            Some(here) => here.run(kernel),
            None => panic!("this machine does not run {self:?}"),
        }
    }
}

impl std::fmt::Display for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Isa::Avx512 => "AVX-512",
            Isa::Avx2 => "AVX2",
            Isa::Portable => "portable",
        })
    }
}

/// An instruction set this machine runs, checked once: what lane types keep (so that running
/// their kernels needs no check per call) and what a [`Kernel`] is handed (so that it may use
/// the set's intrinsics). Only [`Here::new`] and [`Here::detect`] make one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Here(Isa);

impl Here {
    /// `isa`, if this machine runs it.
    pub fn new(isa: Isa) -> Option<Self> {
        isa.runs_here().then_some(Self(isa))
    }

    /// The widest instruction set this machine runs ([`Isa::detect`]).
    pub fn detect() -> Self {
        Self(Isa::detect())
    }

    /// The instruction set.
    #[inline(always)]
    pub fn isa(self) -> Isa {
        self.0
    }

    /// Run `kernel` compiled for this instruction set, which it is handed.
    #[inline(always)]
    pub fn run<K: Kernel>(self, kernel: K) -> K::Output {
        match self.0 {
            // SAFETY: a `Here` is made only for an instruction set this machine runs.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { x86::avx512(kernel) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { x86::avx2(kernel) },
            _ => kernel.run(Self(Isa::Portable)),
        }
    }
}

/// Code compiled for each instruction set by [`Isa::run`]: `run` must be `#[inline(always)]`
/// (and what it calls, down to the loops meant to vectorise), or it is compiled once, for the
/// baseline, whatever the instruction set.
pub trait Kernel {
    type Output;

    /// The code, with the instruction set it is compiled for, which this machine runs: code
    /// may choose intrinsics by it.
    fn run(self, here: Here) -> Self::Output;
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Here, Isa, Kernel};

    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    pub(super) fn avx512<K: Kernel>(kernel: K) -> K::Output {
        kernel.run(Here(Isa::Avx512))
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn avx2<K: Kernel>(kernel: K) -> K::Output {
        kernel.run(Here(Isa::Avx2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Which instruction set the kernel was handed.
    struct Which;

    impl Kernel for Which {
        type Output = Isa;
        #[inline(always)]
        fn run(self, here: Here) -> Isa {
            here.isa()
        }
    }

    #[test]
    fn each_instruction_set_runs_its_version() {
        let here = Isa::all_here();
        assert_eq!(here[0], Isa::Portable);
        assert_eq!(*here.last().expect("portable at least"), Isa::detect());
        for isa in here {
            assert_eq!(isa.run(Which), isa);
        }
    }

    #[test]
    fn instruction_sets_are_named_as_the_variable_takes_them() {
        for isa in [Isa::Avx512, Isa::Avx2, Isa::Portable] {
            let name = format!("{isa:?}").to_ascii_lowercase();
            assert_eq!(Isa::parse(&name), Some(isa));
            assert_eq!(Isa::parse(&name.to_ascii_uppercase()), Some(isa));
        }
        for bad in ["", "sse2", "avx", "avx-512"] {
            assert_eq!(Isa::parse(bad), None, "{bad}");
        }
        // The widest first: a cap picks the widest at or below it.
        assert!(Isa::Portable.width() < Isa::Avx2.width());
        assert!(Isa::Avx2.width() < Isa::Avx512.width());
    }

    #[test]
    fn an_instruction_set_the_machine_lacks_is_refused() {
        for isa in [Isa::Avx2, Isa::Avx512] {
            assert_eq!(Here::new(isa).is_some(), isa.runs_here());
            if !isa.runs_here() {
                let refused = std::panic::catch_unwind(|| isa.run(Which));
                assert!(refused.is_err(), "{isa:?}");
            }
        }
        assert_eq!(Here::detect().isa(), Isa::detect());
    }

    /// A vectorised loop with fused multiply-adds gives the same bits on every instruction
    /// set, and the fused result (one rounding), not the unfused one.
    #[test]
    fn the_versions_agree_bit_for_bit() {
        struct Axpy<'a>(&'a mut [f64; 64], f64);
        impl Kernel for Axpy<'_> {
            type Output = ();
            #[inline(always)]
            fn run(self, _: Here) {
                for x in self.0.iter_mut() {
                    *x = x.mul_add(self.1, 1.0 / 3.0);
                }
            }
        }
        let start: [f64; 64] = std::array::from_fn(|i| 1.0 + f64::from(i as u32) * 1e-3);
        let a = 1.0 + f64::EPSILON;
        let mut want = start;
        for x in &mut want {
            *x = x.mul_add(a, 1.0 / 3.0);
        }
        for isa in Isa::all_here() {
            let mut xs = start;
            isa.run(Axpy(&mut xs, a));
            assert_eq!(xs.map(f64::to_bits), want.map(f64::to_bits), "{isa:?}");
        }
    }
}
