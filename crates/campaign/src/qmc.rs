//! Quasi-random points: an Owen-scrambled Sobol sequence (`sobol_burley`, Burley's hash-based
//! Owen scrambling with Joe-Kuo direction numbers), as a pure function of (seed, index,
//! dimension) like every other draw of a campaign.
//!
//! Why this sequence: scrambling keeps the Sobol points' stratification (any `2^k` consecutive
//! points from an aligned start put one point in each of the `2^k` equal cells of every
//! coordinate, and the net property in projections) and makes every point uniform on the unit
//! cube, so an estimate is unbiased and independent scrambles (seeds) are independent
//! replicates: the spread over seeds is an honest error estimate, where a plain Sobol
//! sequence's is not.
//!
//! The crate's limits, and what this module does with them:
//! - **2^16 points per sequence.** Index `i` is point `i mod 2^16` of the sequence scrambled
//!   with seed `(seed, i / 2^16)`: a campaign longer than 65 536 runs is a union of
//!   independent scrambled blocks, each a full net.
//! - **256 dimensions.** A campaign has at most a few dozen randomised quantities; more is
//!   refused by the callers ([`DIMENSIONS`]).
//! - **`f32` output** (23 bits, a multiple of 2^-23 in `[0, 1)`). The sequence's structure is
//!   in its top 16 bits; the point is moved to the centre of its 2^-23 cell, so it lies in
//!   `(0, 1)` (an inverse normal distribution function never sees 0 or 1) and `1 - u` is exact.

/// Points in one scrambled sequence.
pub const SEQUENCE_LENGTH: u64 = 1 << 16;

/// Dimensions of the sequence.
pub const DIMENSIONS: u32 = sobol_burley::NUM_DIMENSIONS;

/// Coordinate `dimension` of point `index` of the scrambled Sobol sequence of `seed`, in
/// `(0, 1)` (module docs for the blocks of 2^16 points).
///
/// # Panics
/// If `dimension >= DIMENSIONS`.
pub fn point(seed: u64, index: u64, dimension: u32) -> f64 {
    assert!(
        dimension < DIMENSIONS,
        "a Sobol point has {DIMENSIONS} dimensions"
    );
    let block = index / SEQUENCE_LENGTH;
    let within = (index % SEQUENCE_LENGTH) as u32;
    let u = sobol_burley::sample(within, dimension, block_seed(seed, block));
    f64::from(u) + 0.5 / f64::from(1u32 << 23)
}

/// The 32-bit scramble seed of one block: the campaign's 64-bit seed and the block number
/// mixed (splitmix64's finaliser) so that neighbouring seeds and blocks scramble unrelated.
fn block_seed(seed: u64, block: u64) -> u32 {
    let mut z = seed ^ block.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z ^ (z >> 32)) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The property that makes it quasi-random: the first 2^k points put exactly one point in
    /// each of the 2^k equal cells of every coordinate, and the first two coordinates form a
    /// (0, k, 2)-net: one point in every box of 2^a by 2^(k-a) equal cells. (Other pairs of
    /// a Sobol sequence are nets with a larger quality parameter t.) Random points fail this.
    #[test]
    fn the_first_points_are_stratified_in_every_coordinate_and_a_net_in_the_first_pair() {
        for seed in [0, 1, 0xdead_beef] {
            let k = 10;
            let n = 1u64 << k;
            for d in 0..8 {
                let mut seen = vec![0u32; n as usize];
                for i in 0..n {
                    seen[(point(seed, i, d) * n as f64) as usize] += 1;
                }
                assert!(seen.iter().all(|c| *c == 1), "seed {seed} dimension {d}");
            }
            for a in 0..=k {
                let (nx, ny) = (1u64 << a, 1u64 << (k - a));
                let mut seen = vec![0u32; n as usize];
                for i in 0..n {
                    let x = (point(seed, i, 0) * nx as f64) as u64;
                    let y = (point(seed, i, 1) * ny as f64) as u64;
                    seen[(x * ny + y) as usize] += 1;
                }
                assert!(
                    seen.iter().all(|c| *c == 1),
                    "seed {seed}: {nx} x {ny} boxes"
                );
            }
        }
    }

    #[test]
    fn points_are_inside_the_open_cube_and_a_function_of_their_arguments() {
        for i in [0, 1, 7, 65_535, 65_536, 1 << 20] {
            for d in [0, 5, DIMENSIONS - 1] {
                let u = point(3, i, d);
                assert!(u > 0.0 && u < 1.0, "{i} {d}: {u}");
                assert_eq!(u, point(3, i, d));
            }
        }
        assert_ne!(point(3, 5, 0), point(4, 5, 0), "the seed scrambles");
    }

    /// Beyond 2^16 points a new, independently scrambled block starts: it is stratified on
    /// its own and is not a copy of the first.
    #[test]
    fn the_second_block_is_another_scramble() {
        let n = 1u64 << 8;
        let first: Vec<f64> = (0..n).map(|i| point(9, i, 0)).collect();
        let second: Vec<f64> = (0..n).map(|i| point(9, SEQUENCE_LENGTH + i, 0)).collect();
        assert_ne!(first, second);
        let mut seen = vec![0u32; n as usize];
        for u in &second {
            seen[(u * n as f64) as usize] += 1;
        }
        assert!(seen.iter().all(|c| *c == 1));
    }

    #[test]
    fn mean_of_a_smooth_function_converges_faster_than_random() {
        // The integral of x y z over the unit cube is 1/8. With 4096 scrambled Sobol points
        // the error is far below the random-sampling standard error sqrt(var / n) = 2.4e-3.
        let n = 4096u64;
        let mean = (0..n)
            .map(|i| point(5, i, 0) * point(5, i, 1) * point(5, i, 2))
            .sum::<f64>()
            / n as f64;
        assert!((mean - 0.125).abs() < 2e-4, "{mean}");
    }
}
