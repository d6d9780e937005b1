//! The measurement noise of [`BATCH`] runs ([`NoiseLanes`]): what each run's `Noise` measures
//! (module `noise`), bit for bit (`lanes_measure_as_the_runs`), with the sensor noise drawn in
//! blocks, each run's from its own stream in the same order.
//!
//! The block sampler puts a whole block of draws to the first test of `StandardNormal`'s
//! ziggurat at once and leaves the draws that fail it to `StandardNormal` itself. That first
//! test reads rand_distr's private table, copied here ([`ZIG_NORM_X`]); rand_distr is pinned
//! exactly for it, and `first_test_is_the_ziggurats` (every entry the test reads) and
//! `blocks_are_standard_normal` (millions of draws, wedges and tail among them) fail if a
//! version of it samples otherwise.

// The lanes are structure-of-arrays: one index walks several arrays at once.
#![allow(clippy::needless_range_loop)]
use std::convert::Infallible;

use eha_simd::{Here, Isa, Kernel};
use rand::{SeedableRng, TryRng};
use rand_chacha::ChaCha8Core;
use rand_chacha::rand_core::block::Generator;
use rand_distr::{Distribution, StandardNormal};

use super::BATCH;
use crate::noise::Noise;
use crate::scenario::Scenario;

/// Samples per block of sensor noise drawn at once: the block (`BLOCK * BATCH` draws, 8 KiB)
/// stays in L1 beside the rest of a batch's state.
const BLOCK: usize = 32;

// A lane's bit in `NoiseLanes::vibrates`.
const _: () = assert!(BATCH <= 64);

/// The noise of [`BATCH`] runs, lane by lane.
///
/// Every lane still going draws one sensor-noise sample per sample from the start, so lane
/// `i`'s draw at sample `k` is its stream's `k`-th: the lanes draw a block of [`BLOCK`]
/// samples each at once (the generator's loop then runs alone, with no other work between
/// draws), and a lane that stops leaves the rest of its block unread, which changes nothing
/// in the draws of the others. Vibration is drawn as it comes, from the lane's own stream:
/// only jammed samples draw it.
#[derive(Clone, Debug)]
pub(crate) struct NoiseLanes {
    /// The runs' scales and vibration streams; their sensor-noise streams stay unread, the
    /// lanes draw those from `normal`.
    runs: Vec<Noise>,
    /// Lane `i`'s sensor-noise stream: the words of its run's `Noise::normal`.
    normal: Vec<Words>,
    sigma: [f64; BATCH],
    /// Bit `i` set if lane `i`'s run has vibration.
    vibrates: u64,
    /// `block[j][i]`: lane `i`'s draw for the `j`-th sample of the block, unscaled.
    block: Box<[[f64; BATCH]; BLOCK]>,
    /// The next row of `block` to use; `BLOCK` when it is used up.
    at: usize,
    /// What [`Self::refill`] is compiled for.
    isa: Here,
}

impl NoiseLanes {
    /// The noise of the runs of `batch` (at most [`BATCH`]), in lanes from lane 0.
    pub(crate) fn new(batch: &[&Scenario]) -> Self {
        let runs: Vec<Noise> = batch.iter().map(|s| Noise::new(s)).collect();
        Self {
            sigma: std::array::from_fn(|i| runs.get(i).map_or(0.0, |r| r.sigma)),
            normal: batch.iter().map(|s| Words::new(s.noise_seed)).collect(),
            vibrates: (runs.iter().enumerate())
                .map(|(i, r)| u64::from(r.amplitude > 0.0) << i)
                .sum(),
            runs,
            block: Box::new([[0.0; BATCH]; BLOCK]),
            at: BLOCK,
            isa: Here::detect(),
        }
    }

    /// Measure the true positions `x` of the lanes that are `live` into `y`, as
    /// [`Noise::measure`] does for each; the other lanes of `y` keep their values.
    // Inlined into `ObserverLanes::sample`, to be compiled for its instruction set.
    #[inline(always)]
    pub(crate) fn measure(
        &mut self,
        x: &[f64; BATCH],
        jammed: &[bool; BATCH],
        live: &[bool; BATCH],
        y: &mut [f64; BATCH],
    ) {
        if self.at == BLOCK {
            self.refill(live);
        }
        let row = &self.block[self.at];
        self.at += 1;
        for i in 0..BATCH {
            // `Noise::measure`'s sum, chosen rather than branched on so that it vectorises.
            let noisy = if self.sigma[i] > 0.0 {
                x[i] + self.sigma[i] * row[i]
            } else {
                x[i]
            };
            y[i] = if live[i] { noisy } else { y[i] };
        }
        // The lanes that shake, a bit each, found without a branch per lane: few do.
        let mut shaking = 0;
        for i in 0..BATCH {
            shaking |= u64::from(live[i] & jammed[i]) << i;
        }
        shaking &= self.vibrates;
        while shaking != 0 {
            let i = shaking.trailing_zeros() as usize;
            shaking &= shaking - 1;
            y[i] = self.runs[i].shake(y[i], true);
        }
    }

    /// Draw the next block of every live lane that has sensor noise. Out of line (once in
    /// [`BLOCK`] samples), so compiled here for the instruction set found at run time: its
    /// ziggurat test gathers its table entries four or eight to an instruction.
    #[cold]
    fn refill(&mut self, live: &[bool; BATCH]) {
        self.isa.run(Refill { lanes: self, live });
    }
}

/// [`NoiseLanes::refill`] as a kernel compiled per instruction set.
struct Refill<'a> {
    lanes: &'a mut NoiseLanes,
    live: &'a [bool; BATCH],
}

impl Kernel for Refill<'_> {
    type Output = ();

    #[inline(always)]
    fn run(self, here: Here) {
        let lanes = self.lanes;
        for (i, words) in lanes.normal.iter_mut().enumerate() {
            if self.live[i] && lanes.sigma[i] > 0.0 {
                words.draw_block(&mut lanes.block, i, here);
            }
        }
        lanes.at = 0;
    }
}

/// Words ChaCha's core writes at a time: four ChaCha blocks, what `ChaCha8Rng` buffers.
const CORE_WORDS: usize = 64;

// A block's draws, if all pass the ziggurat's first test, take a `u64` each: one output of
// the core, which `Words::top_up` keeps buffered.
const _: () = assert!(2 * BLOCK == CORE_WORDS && BLOCK.is_multiple_of(8));

/// One lane's sensor-noise stream: the words `ChaCha8Rng` seeded alike gives, in the same
/// order (`words_are_chacha8rngs`), but taken straight from its core into a buffer the lane
/// reads ahead in.
///
/// `ChaCha8Rng` is a `BlockRng` over the same core: a `u64` is two consecutive words, low
/// first, and bytes are filled word by word, the rest of a word cut short being dropped.
/// `Words` is an `Rng` that does the same, so that `StandardNormal` can draw from it where
/// the block's own test stops.
#[derive(Clone, Debug)]
struct Words {
    core: ChaCha8Core,
    /// The core's last two outputs, the last in the second half; the words not yet drawn
    /// are `buf[at..]`.
    buf: [u32; 2 * CORE_WORDS],
    at: usize,
}

impl Words {
    fn new(seed: u64) -> Self {
        Self {
            core: ChaCha8Core::seed_from_u64(seed),
            buf: [0; 2 * CORE_WORDS],
            at: 2 * CORE_WORDS,
        }
    }

    /// Draw the stream's next [`BLOCK`] normals into column `lane` of `block`, each what
    /// `StandardNormal` draws from `ChaCha8Rng` (`blocks_are_standard_normal`).
    ///
    /// rand_distr's `StandardNormal` is a ziggurat of 256 boxes: a draw takes one `u64`,
    /// box `i` from its low 8 bits and `u` in [-1, 1) from its top 52, and returns
    /// `x = u * X[i]` if `|x| < X[i + 1]`, as 99 % of draws do; the others draw more words
    /// (the box's wedge, the tail) and may start again. So the whole block's `u64`s are put
    /// to that first test at once, in [`first_test`], and `StandardNormal` itself draws the
    /// first draw that fails it, from the words that draw begins at; the block goes on after.
    ///
    /// `here` is the instruction set the block is compiled for ([`Kernel::run`]'s).
    #[inline(always)]
    fn draw_block(&mut self, block: &mut [[f64; BATCH]; BLOCK], lane: usize, here: Here) {
        let mut j = 0;
        while j < BLOCK {
            self.top_up();
            let mut x = [0.0; BLOCK];
            let words = self.buf[self.at..self.at + 2 * BLOCK]
                .try_into()
                .expect("top_up buffers a block's words");
            let passed = first_test_for(here, words, &mut x);
            if j == 0 && passed == BLOCK {
                // Most blocks: a loop of known length, unrolled.
                for k in 0..BLOCK {
                    block[k][lane] = x[k];
                }
                self.at += 2 * BLOCK;
                return;
            }
            let n = passed.min(BLOCK - j);
            for k in 0..n {
                block[j + k][lane] = x[k];
            }
            self.at += 2 * n;
            j += n;
            if j < BLOCK {
                block[j][lane] = self.slow();
                j += 1;
            }
        }
    }

    /// The next draw, by `StandardNormal` itself: the 1 % that fail the first test.
    #[cold]
    #[inline(never)]
    fn slow(&mut self) -> f64 {
        StandardNormal.sample(self)
    }

    /// Have a block's words buffered: once past the first half, the core's next output
    /// after the last.
    #[inline(always)]
    fn top_up(&mut self) {
        if self.at > CORE_WORDS {
            let (first, last) = self.buf.split_at_mut(CORE_WORDS);
            first.copy_from_slice(last);
            self.at -= CORE_WORDS;
            self.core
                .generate(last.try_into().expect("half the buffer"));
        }
    }

    #[inline]
    fn next_word(&mut self) -> u32 {
        self.top_up();
        self.at += 1;
        self.buf[self.at - 1]
    }
}

impl TryRng for Words {
    type Error = Infallible;

    #[inline]
    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        Ok(self.next_word())
    }

    #[inline]
    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        let lo = self.next_word();
        Ok(u64::from(self.next_word()) << 32 | u64::from(lo))
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        for chunk in dst.chunks_mut(4) {
            chunk.copy_from_slice(&self.next_word().to_le_bytes()[..chunk.len()]);
        }
        Ok(())
    }
}

/// The ziggurat's first test of the [`BLOCK`] draws whose `u64`s are `words`: each draw's
/// `x` into `x`, and how many pass before the first that fails ([`BLOCK`] if none fails).
///
/// rand_distr 0.6.0's `ziggurat` (src/utils.rs) for the symmetric case, to the bit: `i` is
/// the low 8 bits, `u` the top 52 made a float in [2, 4) less 3 (`into_float_with_exponent(1)
/// - 3.0`), and the test `|u * X[i]| < X[i + 1]`.
#[inline(always)]
fn first_test(words: &[u32; 2 * BLOCK], x: &mut [f64; BLOCK]) -> usize {
    let mut failed = 0u64;
    for (k, pair) in words.as_chunks::<2>().0.iter().enumerate() {
        let bits = u64::from(pair[1]) << 32 | u64::from(pair[0]);
        let i = (bits & 0xff) as usize;
        let u = f64::from_bits(bits >> 12 | TWO) - 3.0;
        x[k] = u * ZIG_NORM_X[i];
        let passes = x[k].abs() < ZIG_NORM_X[i + 1];
        failed |= u64::from(!passes) << k;
    }
    (failed.trailing_zeros() as usize).min(BLOCK)
}

/// The exponent bits of [2, 4).
const TWO: u64 = 1024 << 52;

/// [`first_test`] in the version for `here` (the set a [`Kernel`] is handed, inlined into the
/// function compiled for it).
///
/// The vector versions are written out: LLVM makes a `u64` of two `u32`s word by word, and
/// for AVX2 looks the table up entry by entry (for generic x86-64 it takes gathers to be
/// slow); here a vector of `u64`s is one load (x86 is little-endian), the table's entries four
/// or eight to a gather.
#[inline(always)]
fn first_test_for(here: Here, words: &[u32; 2 * BLOCK], x: &mut [f64; BLOCK]) -> usize {
    match here.isa() {
        // SAFETY: a `Here` is made only for an instruction set this machine runs.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { first_test_avx512(words, x) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { first_test_avx2(words, x) },
        _ => first_test(words, x),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn first_test_avx2(words: &[u32; 2 * BLOCK], x: &mut [f64; BLOCK]) -> usize {
    use std::arch::x86_64::*;
    let low_byte = _mm256_set1_epi64x(0xff);
    let two = _mm256_set1_epi64x(TWO as i64);
    let three = _mm256_set1_pd(3.0);
    let sign = _mm256_set1_pd(-0.0);
    let mut failed = 0u64;
    let draws = words.as_chunks::<8>().0.iter();
    for (k, (draws, x)) in draws.zip(x.as_chunks_mut::<4>().0).enumerate() {
        // SAFETY: `draws` are 32 bytes and `x` 4 `f64`s; an index `i` is at most 255, so
        // `X[i]` and `X[i + 1]` are in the table.
        unsafe {
            let bits = _mm256_loadu_si256(draws.as_ptr().cast());
            let i = _mm256_and_si256(bits, low_byte);
            let u = _mm256_or_si256(_mm256_srli_epi64::<12>(bits), two);
            let u = _mm256_sub_pd(_mm256_castsi256_pd(u), three);
            let xk = _mm256_mul_pd(u, _mm256_i64gather_pd::<8>(ZIG_NORM_X.as_ptr(), i));
            _mm256_storeu_pd(x.as_mut_ptr(), xk);
            let bound = _mm256_i64gather_pd::<8>(ZIG_NORM_X[1..].as_ptr(), i);
            // Not `<`: the test fails, as `!(a < b)`.
            let fails = _mm256_cmp_pd::<_CMP_NLT_UQ>(_mm256_andnot_pd(sign, xk), bound);
            failed |= (_mm256_movemask_pd(fails) as u64) << (4 * k);
        }
    }
    (failed.trailing_zeros() as usize).min(BLOCK)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
fn first_test_avx512(words: &[u32; 2 * BLOCK], x: &mut [f64; BLOCK]) -> usize {
    use std::arch::x86_64::*;
    let low_byte = _mm512_set1_epi64(0xff);
    let two = _mm512_set1_epi64(TWO as i64);
    let three = _mm512_set1_pd(3.0);
    let mut failed = 0u64;
    let draws = words.as_chunks::<16>().0.iter();
    for (k, (draws, x)) in draws.zip(x.as_chunks_mut::<8>().0).enumerate() {
        // SAFETY: `draws` are 64 bytes and `x` 8 `f64`s; an index `i` is at most 255, so
        // `X[i]` and `X[i + 1]` are in the table.
        unsafe {
            let bits = _mm512_loadu_si512(draws.as_ptr().cast());
            let i = _mm512_and_si512(bits, low_byte);
            let u = _mm512_or_si512(_mm512_srli_epi64::<12>(bits), two);
            let u = _mm512_sub_pd(_mm512_castsi512_pd(u), three);
            let xk = _mm512_mul_pd(u, _mm512_i64gather_pd::<8>(i, ZIG_NORM_X.as_ptr()));
            _mm512_storeu_pd(x.as_mut_ptr(), xk);
            let bound = _mm512_i64gather_pd::<8>(i, ZIG_NORM_X[1..].as_ptr());
            let fails = _mm512_cmp_pd_mask::<_CMP_NLT_UQ>(_mm512_abs_pd(xk), bound);
            failed |= u64::from(fails) << (8 * k);
        }
    }
    (failed.trailing_zeros() as usize).min(BLOCK)
}

/// The ziggurat's abscissae `X[i]` for the standard normal, `ZIG_NORM_X` of rand_distr
/// 0.6.0's src/ziggurat_tables.rs (private there), copied as it is: rand_distr is MIT or
/// Apache-2.0, (c) the Rand project developers and the Rust project developers. `X[1]` is
/// the tail's start `R`. `first_test_is_the_ziggurat_s` checks every entry the test reads.
// Verbatim, digits and layout, so that it reads against the source.
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
static ZIG_NORM_X: [f64; 257] =
    [3.910757959537090045, 3.654152885361008796, 3.449278298560964462, 3.320244733839166074,
     3.224575052047029100, 3.147889289517149969, 3.083526132001233044, 3.027837791768635434,
     2.978603279880844834, 2.934366867207854224, 2.894121053612348060, 2.857138730872132548,
     2.822877396825325125, 2.790921174000785765, 2.760944005278822555, 2.732685359042827056,
     2.705933656121858100, 2.680514643284522158, 2.656283037575502437, 2.633116393630324570,
     2.610910518487548515, 2.589575986706995181, 2.569035452680536569, 2.549221550323460761,
     2.530075232158516929, 2.511544441625342294, 2.493583041269680667, 2.476149939669143318,
     2.459208374333311298, 2.442725318198956774, 2.426670984935725972, 2.411018413899685520,
     2.395743119780480601, 2.380822795170626005, 2.366237056715818632, 2.351967227377659952,
     2.337996148795031370, 2.324308018869623016, 2.310888250599850036, 2.297723348901329565,
     2.284800802722946056, 2.272108990226823888, 2.259637095172217780, 2.247375032945807760,
     2.235313384928327984, 2.223443340090905718, 2.211756642882544366, 2.200245546609647995,
     2.188902771624720689, 2.177721467738641614, 2.166695180352645966, 2.155817819875063268,
     2.145083634046203613, 2.134487182844320152, 2.124023315687815661, 2.113687150684933957,
     2.103474055713146829, 2.093379631137050279, 2.083399693996551783, 2.073530263516978778,
     2.063767547809956415, 2.054107931648864849, 2.044547965215732788, 2.035084353727808715,
     2.025713947862032960, 2.016433734904371722, 2.007240830558684852, 1.998132471356564244,
     1.989106007615571325, 1.980158896898598364, 1.971288697931769640, 1.962493064942461896,
     1.953769742382734043, 1.945116560006753925, 1.936531428273758904, 1.928012334050718257,
     1.919557336591228847, 1.911164563769282232, 1.902832208548446369, 1.894558525668710081,
     1.886341828534776388, 1.878180486290977669, 1.870072921069236838, 1.862017605397632281,
     1.854013059758148119, 1.846057850283119750, 1.838150586580728607, 1.830289919680666566,
     1.822474540091783224, 1.814703175964167636, 1.806974591348693426, 1.799287584547580199,
     1.791640986550010028, 1.784033659547276329, 1.776464495522344977, 1.768932414909077933,
     1.761436365316706665, 1.753975320315455111, 1.746548278279492994, 1.739154261283669012,
     1.731792314050707216, 1.724461502945775715, 1.717160915015540690, 1.709889657069006086,
     1.702646854797613907, 1.695431651932238548, 1.688243209434858727, 1.681080704722823338,
     1.673943330923760353, 1.666830296159286684, 1.659740822855789499, 1.652674147080648526,
     1.645629517902360339, 1.638606196773111146, 1.631603456932422036, 1.624620582830568427,
     1.617656869570534228, 1.610711622367333673, 1.603784156023583041, 1.596873794420261339,
     1.589979870021648534, 1.583101723393471438, 1.576238702733332886, 1.569390163412534456,
     1.562555467528439657, 1.555733983466554893, 1.548925085471535512, 1.542128153226347553,
     1.535342571438843118, 1.528567729435024614, 1.521803020758293101, 1.515047842773992404,
     1.508301596278571965, 1.501563685112706548, 1.494833515777718391, 1.488110497054654369,
     1.481394039625375747, 1.474683555695025516, 1.467978458615230908, 1.461278162507407830,
     1.454582081885523293, 1.447889631277669675, 1.441200224845798017, 1.434513276002946425,
     1.427828197027290358, 1.421144398672323117, 1.414461289772464658, 1.407778276843371534,
     1.401094763676202559, 1.394410150925071257, 1.387723835686884621, 1.381035211072741964,
     1.374343665770030531, 1.367648583594317957, 1.360949343030101844, 1.354245316759430606,
     1.347535871177359290, 1.340820365893152122, 1.334098153216083604, 1.327368577624624679,
     1.320630975217730096, 1.313884673146868964, 1.307128989027353860, 1.300363230327433728,
     1.293586693733517645, 1.286798664489786415, 1.279998415710333237, 1.273185207661843732,
     1.266358287014688333, 1.259516886060144225, 1.252660221891297887, 1.245787495544997903,
     1.238897891102027415, 1.231990574742445110, 1.225064693752808020, 1.218119375481726552,
     1.211153726239911244, 1.204166830140560140, 1.197157747875585931, 1.190125515422801650,
     1.183069142678760732, 1.175987612011489825, 1.168879876726833800, 1.161744859441574240,
     1.154581450355851802, 1.147388505416733873, 1.140164844363995789, 1.132909248648336975,
     1.125620459211294389, 1.118297174115062909, 1.110938046009249502, 1.103541679420268151,
     1.096106627847603487, 1.088631390649514197, 1.081114409698889389, 1.073554065787871714,
     1.065948674757506653, 1.058296483326006454, 1.050595664586207123, 1.042844313139370538,
     1.035040439828605274, 1.027181966030751292, 1.019266717460529215, 1.011292417434978441,
     1.003256679539591412, 0.995156999629943084, 0.986990747093846266, 0.978755155288937750,
     0.970447311058864615, 0.962064143217605250, 0.953602409875572654, 0.945058684462571130,
     0.936429340280896860, 0.927710533396234771, 0.918898183643734989, 0.909987953490768997,
     0.900975224455174528, 0.891855070726792376, 0.882622229578910122, 0.873271068082494550,
     0.863795545546826915, 0.854189171001560554, 0.844444954902423661, 0.834555354079518752,
     0.824512208745288633, 0.814306670128064347, 0.803929116982664893, 0.793369058833152785,
     0.782615023299588763, 0.771654424216739354, 0.760473406422083165, 0.749056662009581653,
     0.737387211425838629, 0.725446140901303549, 0.713212285182022732, 0.700661841097584448,
     0.687767892786257717, 0.674499822827436479, 0.660822574234205984, 0.646695714884388928,
     0.632072236375024632, 0.616896989996235545, 0.601104617743940417, 0.584616766093722262,
     0.567338257040473026, 0.549151702313026790, 0.529909720646495108, 0.509423329585933393,
     0.487443966121754335, 0.463634336771763245, 0.437518402186662658, 0.408389134588000746,
     0.375121332850465727, 0.335737519180459465, 0.286174591747260509, 0.215241895913273806,
     0.000000000000000000];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::PlantKind;
    use eha_plant::{Fault, FaultKind};
    use rand_chacha::ChaCha8Rng;

    /// Lanes that start, stop and jam at different samples, with and without sensor noise
    /// and vibration, measure bit for bit what their runs' own [`Noise`] measures.
    #[test]
    fn lanes_measure_as_the_runs() {
        let base = Scenario::paper(PlantKind::Full);
        let batch: Vec<Scenario> = (0..BATCH - 3)
            .map(|i| Scenario {
                sigma_y: [0.0, 1e-5, 3e-4][i % 3],
                noise_seed: 50 + i as u64,
                fault: base.fault.map(|f| Fault {
                    kind: FaultKind::Jam {
                        position: None,
                        vibration: [0.0, 0.01][i % 2],
                    },
                    ..f
                }),
                ..base
            })
            .collect();
        let refs: Vec<&Scenario> = batch.iter().collect();
        for isa in Isa::all_here() {
            let mut lanes = NoiseLanes::new(&refs);
            lanes.isa = Here::new(isa).expect("all_here");
            let mut runs: Vec<Noise> = batch.iter().map(Noise::new).collect();
            measure_as_the_runs(&mut lanes, &mut runs);
        }
    }

    fn measure_as_the_runs(lanes: &mut NoiseLanes, runs: &mut [Noise]) {
        let mut y = [0.0; BATCH];
        for k in 0..5 * BLOCK + 7 {
            let x: [f64; BATCH] = std::array::from_fn(|i| 0.01 * i as f64 - 1e-3 * k as f64);
            let live: [bool; BATCH] = std::array::from_fn(|i| i < runs.len() && k < 40 * i + 9);
            let jammed: [bool; BATCH] = std::array::from_fn(|i| (k / 5 + i) % 3 == 0);
            let before = y;
            lanes.measure(&x, &jammed, &live, &mut y);
            for i in 0..BATCH {
                let want = if live[i] {
                    runs[i].measure(x[i], jammed[i])
                } else {
                    before[i]
                };
                assert_eq!(
                    y[i].to_bits(),
                    want.to_bits(),
                    "{:?}: sample {k}, lane {i}",
                    lanes.isa
                );
            }
        }
    }

    /// [`Words`] gives the words `ChaCha8Rng` gives, through each of its methods in any mix,
    /// across the core's buffers, and read ahead as a block reads them: a block's `u64`s
    /// are `next_u64`'s, whatever word the block starts at.
    #[test]
    fn words_are_chacha8rngs() {
        use rand::Rng;
        for seed in [0, 1, 1000, u64::MAX] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut words = Words::new(seed);
            for step in 0..200 {
                match step % 5 {
                    0 => assert_eq!(words.next_u64(), rng.next_u64()),
                    1 => assert_eq!(words.next_u32(), rng.next_u32()),
                    2 => {
                        let n = step % 23;
                        let (mut got, mut want) = ([0u8; 23], [0u8; 23]);
                        words.fill_bytes(&mut got[..n]);
                        rng.fill_bytes(&mut want[..n]);
                        assert_eq!(got, want, "seed {seed}, step {step}");
                    }
                    _ => {
                        words.top_up();
                        let block = &words.buf[words.at..words.at + 2 * BLOCK];
                        for pair in block.as_chunks::<2>().0 {
                            let bits = u64::from(pair[1]) << 32 | u64::from(pair[0]);
                            assert_eq!(bits, rng.next_u64(), "seed {seed}, step {step}");
                        }
                        words.at += 2 * BLOCK;
                    }
                }
            }
            assert_eq!(words.next_u64(), rng.next_u64());
        }
    }

    /// One `u64` given, then a ChaCha stream, counting the `u64`s drawn.
    struct Given {
        first: Option<u64>,
        rest: ChaCha8Rng,
        drawn: usize,
    }

    impl TryRng for Given {
        type Error = Infallible;

        fn try_next_u32(&mut self) -> Result<u32, Infallible> {
            unreachable!("StandardNormal draws u64s")
        }

        fn try_next_u64(&mut self) -> Result<u64, Infallible> {
            use rand::Rng;
            self.drawn += 1;
            Ok(self.first.take().unwrap_or_else(|| self.rest.next_u64()))
        }

        fn try_fill_bytes(&mut self, _: &mut [u8]) -> Result<(), Infallible> {
            unreachable!("StandardNormal draws u64s")
        }
    }

    /// Whether the draw of `bits` passes the first test, checked against `StandardNormal` in
    /// every version of [`first_test`] that runs here: it passes if `StandardNormal` draws no
    /// other word for it, and is then `StandardNormal`'s to the bit.
    fn first_test_agrees(bits: u64) -> bool {
        let mut rng = Given {
            first: Some(bits),
            rest: ChaCha8Rng::seed_from_u64(bits),
            drawn: 0,
        };
        let want: f64 = StandardNormal.sample(&mut rng);
        let want_passes = rng.drawn == 1;
        let mut words = [0; 2 * BLOCK];
        words[..2].copy_from_slice(&[bits as u32, (bits >> 32) as u32]);
        for isa in Isa::all_here() {
            let mut x = [0.0; BLOCK];
            let here = Here::new(isa).expect("all_here");
            let passes = first_test_for(here, &words, &mut x) > 0;
            assert_eq!(passes, want_passes, "{isa:?}: {bits:#x}");
            if passes {
                assert_eq!(x[0].to_bits(), want.to_bits(), "{isa:?}: {bits:#x}");
            }
        }
        want_passes
    }

    /// The copied table is rand_distr's at every entry the first test reads: in each box
    /// `i`, the last `u` of either sign that passes, which hangs on both `X[i]` (the `x`
    /// drawn and tested) and `X[i + 1]` (the bound), passes in `StandardNormal` too with the
    /// same `x`, and the next `u` out fails in both.
    #[test]
    fn first_test_is_the_ziggurats() {
        // `u` is -1 at fraction 0, 0 at `HALF`, and rises with the fraction.
        const HALF: u64 = 1 << 51;
        let bits = |fraction: u64, i: u64| fraction << 12 | i;
        for i in 0..255 {
            // The last fraction that passes, between `pass` (passes) and `fail`.
            let (mut pass, mut fail) = (HALF, (1 << 52) - 1);
            assert!(first_test_agrees(bits(pass, i)) && !first_test_agrees(bits(fail, i)));
            while fail - pass > 1 {
                let mid = pass + (fail - pass) / 2;
                if first_test_agrees(bits(mid, i)) {
                    pass = mid;
                } else {
                    fail = mid;
                }
            }
            // The same down to -1.
            let (mut pass, mut fail) = (HALF, 0);
            assert!(first_test_agrees(bits(pass, i)) && !first_test_agrees(bits(fail, i)));
            while pass - fail > 1 {
                let mid = fail + (pass - fail) / 2;
                if first_test_agrees(bits(mid, i)) {
                    pass = mid;
                } else {
                    fail = mid;
                }
            }
        }
        // The last box is all wedge: `X[256]` is 0.
        assert!(!first_test_agrees(bits(HALF, 255)));
    }

    /// Millions of draws of many lanes, every lane's block by block, are what
    /// `StandardNormal` draws from each lane's `ChaCha8Rng`, bit for bit, on every
    /// instruction set: draws that fail the first test (wedges, the tail) among them.
    #[test]
    fn blocks_are_standard_normal() {
        use rand::Rng;
        const REFILLS: usize = 1300;
        for isa in Isa::all_here() {
            let (mut slow, mut tail) = (0, 0);
            for first_seed in [0, 7_000_000_000] {
                let batch: Vec<Scenario> = (0..BATCH)
                    .map(|i| Scenario {
                        sigma_y: 1.0,
                        noise_seed: first_seed + i as u64 * 7919,
                        ..Scenario::paper(PlantKind::Full)
                    })
                    .collect();
                let refs: Vec<&Scenario> = batch.iter().collect();
                let mut lanes = NoiseLanes::new(&refs);
                lanes.isa = Here::new(isa).expect("all_here");
                let mut rngs: Vec<ChaCha8Rng> = batch
                    .iter()
                    .map(|s| ChaCha8Rng::seed_from_u64(s.noise_seed))
                    .collect();
                for r in 0..REFILLS {
                    lanes.refill(&[true; BATCH]);
                    for (i, rng) in rngs.iter_mut().enumerate() {
                        for j in 0..BLOCK {
                            let before = rng.get_word_pos();
                            let want: f64 = StandardNormal.sample(rng);
                            let got = lanes.block[j][i];
                            assert_eq!(
                                got.to_bits(),
                                want.to_bits(),
                                "{isa:?}, block {r}, lane {i}, draw {j}"
                            );
                            slow += usize::from(rng.get_word_pos() - before > 2);
                            tail += usize::from(want.abs() >= ZIG_NORM_X[1]);
                        }
                    }
                }
                assert_eq!(lanes.normal[0].next_u64(), rngs[0].next_u64());
            }
            // Of 2.7 million draws, about 1 % fail the first test, 0.03 % in the tail.
            assert!(
                slow > 10_000 && tail > 300,
                "{isa:?}: {slow} slow, {tail} in the tail"
            );
        }
    }
}
