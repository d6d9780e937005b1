//! What a campaign report says, computed as plain data from a results folder: the thresholds
//! tuned for a false-alarm target and the paper's, the detector to use, what drives false
//! alarms (Spearman rank correlations) and results by fault kind. Rendering it (Markdown,
//! SVG) is the program's job.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use eha_campaign::{Campaign, Decision, SummaryRow, choose_threshold};
use eha_sim::DetectorName;

use crate::error::Result;
use crate::read::{ResultFile, read_summary};
use crate::schema::{runs as r, scores as s};
use crate::tables::VERSION_KEY;

/// Rows of `scores.parquet` read at a time.
const PIECE_ROWS: usize = 64 * 1024;

/// A campaign's results, analysed.
#[derive(Clone, Debug)]
pub struct Analysis {
    pub campaign: Campaign,
    /// The program that wrote the results (`unknown` when the footer lacks it).
    pub version: String,
    pub rows: Vec<SummaryRow>,
    /// The detectors in the results, in the summary's order (the campaign's).
    pub detectors: Vec<DetectorName>,
    /// The false-alarm target the thresholds are tuned for.
    pub target: f64,
    /// The decision of the stopping rule that stopped the campaign (`stop.toml`), if one
    /// did: then `tuned` and `paper` carry its intervals ([`Decision::claim`]), as `tune`
    /// judges them, and `rows` the summary's one-look intervals.
    pub stopped: Option<Decision>,
    /// Per detector (as `detectors`), its tuned threshold, if one meets the target.
    pub tuned: Vec<Option<SummaryRow>>,
    /// Per detector, the paper's threshold (gamma = 1 at the first confirmation count), if
    /// it is on the grid.
    pub paper: Vec<Option<SummaryRow>>,
    /// Per detector, its scores at its tuned threshold (none where none is tuned).
    pub tuned_scores: Vec<Vec<TunedScore>>,
    /// Per detector, each varying sampled quantity's rank correlation with the fault-free
    /// peak ratio, in file order.
    pub drivers: Vec<Vec<(String, f64)>>,
    /// Missed detections and latency per fault kind at the tuned thresholds.
    pub by_fault_kind: Vec<KindRow>,
    /// Per detector, the largest fault-free peak ratio among the counted runs in which no
    /// fault engaged, with its run id and the number of such runs: what sampling found, for a
    /// worst-case search to be read against.
    pub peak_max: Vec<Option<PeakMax>>,
}

/// The largest fault-free peak ratio of a campaign's runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeakMax {
    pub value: f64,
    pub run_id: u64,
    /// Counted runs in which no fault engaged.
    pub of_runs: u64,
}

/// One score of a run at a tuned threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TunedScore {
    pub run_id: u64,
    pub detected: Option<bool>,
    /// s.
    pub latency: Option<f64>,
}

/// One detector's results on one kind of fault, at its tuned threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct KindRow {
    pub detector: DetectorName,
    pub threshold: SummaryRow,
    /// `jam at onset`, `jam at position`, `friction`, `force`.
    pub kind: String,
    pub fault_runs: u64,
    pub missed: u64,
    /// Median latency over the detected runs (nearest rank, as the summary's), s.
    pub median_latency: Option<f64>,
}

impl Analysis {
    /// Analyse the results in `dir` (a complete campaign folder) for the false-alarm target
    /// `max_false_alarm`.
    pub fn of(dir: &Path, max_false_alarm: f64) -> Result<Self> {
        let rows = read_summary(&dir.join("summary.parquet"))?;
        let summary = ResultFile::read(&dir.join("summary.parquet"))?;
        let campaign = Campaign::load(&dir.join("campaign.toml"))?;
        let version = summary.meta(VERSION_KEY).unwrap_or("unknown").to_owned();
        let first_nc = campaign.grid.confirmations[0];
        let mut detectors: Vec<DetectorName> = Vec::new();
        for r in &rows {
            if !detectors.contains(&r.detector) {
                detectors.push(r.detector.clone());
            }
        }
        // The rows claims are judged on: a stopped campaign's with its rule's intervals.
        let stopped = crate::read_decision(dir)?;
        let mut claims = rows.clone();
        if let Some(decision) = &stopped {
            decision.claim(&mut claims);
        }
        let tuned: Vec<Option<SummaryRow>> = detectors
            .iter()
            .map(|d| choose_threshold(&claims, d.as_str(), max_false_alarm).cloned())
            .collect();
        let paper = detectors
            .iter()
            .map(|d| {
                claims
                    .iter()
                    .find(|r| {
                        r.detector == *d && (r.gamma - 1.0).abs() < 1e-12 && r.n_c == first_nc
                    })
                    .cloned()
            })
            .collect();
        let fault_free = FaultFree::read(dir)?;
        let drivers = drivers(&fault_free, &detectors)?;
        let peak_max = peak_max(&fault_free, &detectors)?;
        let tuned_scores = scores_at(dir, &detectors, &tuned)?;
        let by_fault_kind = by_fault_kind(dir, &detectors, &tuned, &tuned_scores)?;
        Ok(Self {
            campaign,
            version,
            rows,
            detectors,
            target: max_false_alarm,
            stopped,
            tuned,
            paper,
            tuned_scores,
            drivers,
            by_fault_kind,
            peak_max,
        })
    }

    /// The summary rows of `detector` at `n_c` confirmations, by gamma.
    pub fn curve(&self, detector: &str, n_c: u32) -> Vec<&SummaryRow> {
        self.rows
            .iter()
            .filter(|r| r.detector == detector && r.n_c == n_c)
            .collect()
    }

    /// The detector to use: of those with a tuned threshold, the one missing fewest faults.
    pub fn best(&self) -> Option<(&DetectorName, &SummaryRow)> {
        let md = |r: &SummaryRow| r.md.map_or(0.0, |m| m.0);
        self.detectors
            .iter()
            .zip(&self.tuned)
            .filter_map(|(d, r)| r.as_ref().map(|r| (d, r)))
            .min_by(|a, b| md(a.1).total_cmp(&md(b.1)))
    }
}

/// The scores at each detector's tuned threshold (empty where none is tuned), read from
/// `scores.parquet` piece by piece: memory does not grow with the 16 or more score rows of
/// every run, only with the one row per run and tuned threshold it keeps.
fn scores_at(
    dir: &Path,
    detectors: &[DetectorName],
    tuned: &[Option<SummaryRow>],
) -> Result<Vec<Vec<TunedScore>>> {
    let path = dir.join("scores.parquet");
    let mut kept: Vec<Vec<TunedScore>> = tuned.iter().map(|_| Vec::new()).collect();
    for piece in eha_store::read_parquet_pieces(&path, PIECE_ROWS)? {
        let piece = ResultFile::from_table(piece?, &path);
        let (run, det, gamma, n_c) = (
            piece.u64s(&s::RUN_ID)?,
            piece.texts(&s::DETECTOR)?,
            piece.f64s_full(&s::GAMMA)?,
            piece.u64s(&s::N_C)?,
        );
        let (detected, latency) = (piece.bools(&s::DETECTED)?, piece.f64s(&s::LATENCY_S)?);
        for (t, (d, row)) in detectors.iter().zip(tuned).enumerate() {
            let Some(r) = row else { continue };
            for i in 0..run.len() {
                if det.get(i) == Some(d.as_str())
                    && gamma[i] == r.gamma
                    && n_c[i] == u64::from(r.n_c)
                {
                    kept[t].push(TunedScore {
                        run_id: run[i],
                        detected: detected[i],
                        latency: latency[i],
                    });
                }
            }
        }
    }
    Ok(kept)
}

/// Missed detections and median latency per fault kind at the tuned thresholds: which faults
/// a threshold catches late or not at all.
fn by_fault_kind(
    dir: &Path,
    detectors: &[DetectorName],
    tuned: &[Option<SummaryRow>],
    at_tuned: &[Vec<TunedScore>],
) -> Result<Vec<KindRow>> {
    let runs = ResultFile::read(&dir.join("runs.parquet"))?;
    let (ids, kind, lock) = (
        runs.u64s(&r::RUN_ID)?,
        runs.strs(&r::FAULT_KIND)?,
        runs.strs(&r::JAM_LOCK)?,
    );
    let kind_of: HashMap<u64, String> = (0..ids.len())
        .map(|i| {
            let k = kind[i].clone().unwrap_or_default();
            (
                ids[i],
                lock[i]
                    .as_ref()
                    .map_or(k.clone(), |l| format!("{k} at {l}")),
            )
        })
        .collect();
    let mut table = Vec::new();
    for ((d, row), rows) in detectors.iter().zip(tuned).zip(at_tuned) {
        let Some(r) = row else { continue };
        let mut per_kind: BTreeMap<&str, (u64, u64, Vec<f64>)> = BTreeMap::new();
        for score in rows {
            let Some(hit) = score.detected else { continue };
            let entry = per_kind.entry(kind_of[&score.run_id].as_str()).or_default();
            entry.0 += 1;
            entry.1 += u64::from(!hit);
            entry.2.extend(score.latency);
        }
        for (k, (n, missed, mut lat)) in per_kind {
            lat.sort_by(f64::total_cmp);
            // Nearest rank, as the summary's percentiles.
            let median_latency = (!lat.is_empty()).then(|| lat[(lat.len() - 1) / 2]);
            table.push(KindRow {
                detector: d.clone(),
                threshold: r.clone(),
                kind: k.to_owned(),
                fault_runs: n,
                missed,
                median_latency,
            });
        }
    }
    Ok(table)
}

/// `runs.parquet` and its counted runs in which no fault engaged (row indices), read once for
/// both [`drivers`] and [`peak_max`].
struct FaultFree {
    runs: ResultFile,
    keep: Vec<usize>,
}

impl FaultFree {
    fn read(dir: &Path) -> Result<Self> {
        let runs = ResultFile::read(&dir.join("runs.parquet"))?;
        let engaged = runs.f64s(&r::ENGAGED_S)?;
        let diverged = runs.bools(&r::DIVERGED)?;
        let keep = (0..engaged.len())
            .filter(|&i| engaged[i].is_none() && diverged[i] == Some(false))
            .collect();
        Ok(Self { runs, keep })
    }
}

/// Per detector, the rank correlation of every varying sampled quantity with the fault-free
/// peak ratio, over the counted runs in which no fault engaged.
fn drivers(fault_free: &FaultFree, detectors: &[DetectorName]) -> Result<Vec<Vec<(String, f64)>>> {
    let FaultFree { runs, keep } = fault_free;
    detectors
        .iter()
        .map(|det| {
            let peak = runs.f64s(&r::PEAK_RATIO.of(det.as_str()))?;
            let mut out = Vec::new();
            for p in &r::SAMPLED {
                let values = runs.f64s_full(p)?;
                let rows: Vec<(f64, f64)> = keep
                    .iter()
                    .filter_map(|&i| Some((values[i], peak[i]?)))
                    .collect();
                if let Some(rho) = spearman(&rows) {
                    out.push((p.name().to_owned(), rho));
                }
            }
            Ok(out)
        })
        .collect()
}

/// Per detector, the largest fault-free peak ratio over the counted runs in which no fault
/// engaged (those [`drivers`] ranks).
fn peak_max(fault_free: &FaultFree, detectors: &[DetectorName]) -> Result<Vec<Option<PeakMax>>> {
    let FaultFree { runs, keep } = fault_free;
    let ids = runs.u64s(&r::RUN_ID)?;
    detectors
        .iter()
        .map(|det| {
            let peak = runs.f64s(&r::PEAK_RATIO.of(det.as_str()))?;
            let best = keep.iter().filter_map(|&i| Some((peak[i]?, ids[i]))).fold(
                None,
                |acc: Option<(f64, u64)>, (v, id)| match acc {
                    Some((b, _)) if b >= v => acc,
                    _ => Some((v, id)),
                },
            );
            Ok(best.map(|(value, run_id)| PeakMax {
                value,
                run_id,
                of_runs: keep.len() as u64,
            }))
        })
        .collect()
}

/// Spearman's rank correlation (ties get their mean rank); `None` when either side is constant
/// or there are fewer than 3 pairs.
pub fn spearman(pairs: &[(f64, f64)]) -> Option<f64> {
    if pairs.len() < 3 {
        return None;
    }
    let ranks = |v: Vec<f64>| -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            let mean = (i + j) as f64 / 2.0;
            for &k in &idx[i..=j] {
                r[k] = mean;
            }
            i = j + 1;
        }
        r
    };
    let (a, b) = (
        ranks(pairs.iter().map(|p| p.0).collect()),
        ranks(pairs.iter().map(|p| p.1).collect()),
    );
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(&b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let (va, vb) = (
        a.iter().map(|x| (x - ma).powi(2)).sum::<f64>(),
        b.iter().map(|y| (y - mb).powi(2)).sum::<f64>(),
    );
    (va > 0.0 && vb > 0.0).then(|| cov / (va * vb).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::folder::{CampaignFolder, Existing, Opened};
    use crate::testing::{campaign, records};

    #[test]
    fn spearman_is_one_for_monotone_data_and_handles_ties() {
        let up: Vec<(f64, f64)> = (0..10)
            .map(|i| (f64::from(i), f64::from(i).exp()))
            .collect();
        assert!((spearman(&up).unwrap() - 1.0).abs() < 1e-12);
        let down: Vec<(f64, f64)> = (0..10).map(|i| (f64::from(i), -f64::from(i))).collect();
        assert!((spearman(&down).unwrap() + 1.0).abs() < 1e-12);
        // Reference: scipy.stats.spearmanr([1, 2, 2, 3], [1, 3, 2, 4]) = 0.9486832980505138.
        let ties = [(1.0, 1.0), (2.0, 3.0), (2.0, 2.0), (3.0, 4.0)];
        assert!((spearman(&ties).unwrap() - 0.948_683_298_050_513_8).abs() < 1e-12);
        assert_eq!(
            spearman(&[(1.0, 1.0), (1.0, 2.0), (1.0, 3.0)]),
            None,
            "constant side"
        );
    }

    #[test]
    fn the_analysis_agrees_with_the_summary_it_reads() {
        let dir = tempfile::tempdir().unwrap();
        let c = campaign();
        let Opened::Ready(f) =
            CampaignFolder::open(dir.path(), &c, None, 0..c.runs, Existing::Refuse).unwrap()
        else {
            panic!()
        };
        f.write_chunk(&records(&c, 0..c.runs)).unwrap();
        f.assemble(&c).unwrap();
        let a = Analysis::of(dir.path(), 1.0).unwrap();
        assert_eq!(a.detectors, c.detectors().unwrap().names());
        // A target of 1 is met by every threshold: the smallest gamma is tuned.
        for (d, tuned) in a.detectors.iter().zip(&a.tuned) {
            let tuned = tuned.as_ref().unwrap();
            assert_eq!(tuned.detector, *d);
            assert!((tuned.gamma - c.grid.gammas[0]).abs() < 1e-12);
        }
        for (row, scores) in a.tuned.iter().zip(&a.tuned_scores) {
            assert_eq!(scores.len() as u64, row.as_ref().unwrap().runs);
        }
        // The per-kind table adds up to the fault runs and misses of the summary.
        for (d, tuned) in a.detectors.iter().zip(&a.tuned) {
            let tuned = tuned.as_ref().unwrap();
            let rows = a.by_fault_kind.iter().filter(|k| k.detector == *d);
            let (n, missed) = rows.fold((0, 0), |(n, m), k| (n + k.fault_runs, m + k.missed));
            assert_eq!((n, missed), (tuned.fault_runs, tuned.missed));
        }
        assert!(a.best().is_some());
    }
}
