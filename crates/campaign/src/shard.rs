//! Splitting a campaign across machines: shard `I` of `N` runs one contiguous range of run
//! ids, so its share depends on (I, N, runs) only, never on threads or timing, and the
//! shards' results laid end to end in shard order are the campaign's results in run-id
//! order.
//!
//! The index and count come from `--shard I/N`, or from the scheduler's environment:
//! Slurm job arrays (`SLURM_ARRAY_TASK_ID` relative to `SLURM_ARRAY_TASK_MIN`, in steps of
//! `SLURM_ARRAY_TASK_STEP`, out of `SLURM_ARRAY_TASK_COUNT`) and Kubernetes indexed jobs
//! (`JOB_COMPLETION_INDEX`, with the count given explicitly, since the pod is not told it).

use std::fmt;
use std::ops::Range;

/// Shard `index` of `count` (`index < count`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

/// Where a shard's index and count came from, for messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardSource {
    /// `--shard I/N`.
    Flag,
    /// A Slurm job array.
    Slurm,
    /// A Kubernetes indexed job.
    Kubernetes,
}

impl fmt::Display for ShardSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Flag => "--shard",
            Self::Slurm => "the Slurm job array (SLURM_ARRAY_TASK_*)",
            Self::Kubernetes => "the Kubernetes indexed job (JOB_COMPLETION_INDEX)",
        })
    }
}

/// A shard that cannot be: the message names the flag or variable and what is allowed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ShardError(String);

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// `I/N`, as given to `--shard`.
    pub fn parse(text: &str) -> Result<Self, ShardError> {
        let bad = |why: &str| ShardError(format!("--shard {text}: {why}; expected I/N, e.g. 0/4"));
        let (i, n) = text.split_once('/').ok_or_else(|| bad("no `/`"))?;
        let index = i
            .trim()
            .parse::<u64>()
            .map_err(|_| bad("I is not a whole number"))?;
        let count = n
            .trim()
            .parse::<u64>()
            .map_err(|_| bad("N is not a whole number"))?;
        Self::new(index, count).map_err(|e| ShardError(format!("--shard {text}: {}", e.0)))
    }

    /// Shard `index` of `count`, checked.
    pub fn new(index: u64, count: u64) -> Result<Self, ShardError> {
        if count == 0 {
            return Err(ShardError("the shard count must be at least 1".into()));
        }
        if index >= count {
            return Err(ShardError(format!(
                "shard index {index} is out of range: allowed 0 to {}",
                count - 1
            )));
        }
        Ok(Self { index, count })
    }

    /// The run ids of this shard among `runs`: `[I R / N, (I + 1) R / N)`. The shards tile
    /// `0..runs` in order and differ in size by at most one run.
    pub fn runs(&self, runs: u64) -> Range<u64> {
        let at = |i: u64| (u128::from(i) * u128::from(runs) / u128::from(self.count)) as u64;
        at(self.index)..at(self.index + 1)
    }

    /// The shard's folder inside the campaign's output folder: `shard=I`.
    pub fn folder_name(&self) -> String {
        format!("shard={}", self.index)
    }

    /// The shard the scheduler's environment gives (`lookup` reads a variable), or `None`
    /// outside a job array or indexed job. `count` is the `--shards` flag: required for a
    /// Kubernetes indexed job, checked against the array's size under Slurm.
    pub fn from_env(
        lookup: impl Fn(&str) -> Option<String>,
        count: Option<u64>,
    ) -> Result<Option<(Self, ShardSource)>, ShardError> {
        let number = |name: &str| -> Result<Option<u64>, ShardError> {
            lookup(name)
                .map(|v| {
                    v.trim()
                        .parse::<u64>()
                        .map_err(|_| ShardError(format!("{name}={v}: not a whole number")))
                })
                .transpose()
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let need = |name: &str| {
                number(name)?.ok_or_else(|| {
                    ShardError(format!(
                        "SLURM_ARRAY_TASK_ID is set but {name} is not; \
                         give the shard explicitly with --shard I/N"
                    ))
                })
            };
            let (min, tasks) = (
                need("SLURM_ARRAY_TASK_MIN")?,
                need("SLURM_ARRAY_TASK_COUNT")?,
            );
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let offset = id.checked_sub(min).filter(|o| o % step == 0).ok_or_else(|| {
                ShardError(format!(
                    "SLURM_ARRAY_TASK_ID={id} is not MIN + k STEP (MIN = {min}, STEP = {step}); \
                     submit a contiguous array such as --array=0-{}",
                    tasks.saturating_sub(1)
                ))
            })?;
            if let Some(n) = count.filter(|&n| n != tasks) {
                return Err(ShardError(format!(
                    "--shards {n} disagrees with SLURM_ARRAY_TASK_COUNT={tasks}"
                )));
            }
            let shard = Self::new(offset / step, tasks).map_err(|e| {
                ShardError(format!(
                    "SLURM_ARRAY_TASK_ID={id}: {} (SLURM_ARRAY_TASK_COUNT={tasks}); \
                     submit a contiguous array such as --array=0-{}",
                    e.0,
                    tasks.saturating_sub(1)
                ))
            })?;
            return Ok(Some((shard, ShardSource::Slurm)));
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = count.ok_or_else(|| {
                ShardError(
                    "JOB_COMPLETION_INDEX is set but the shard count is not: pass --shards N \
                     (the indexed job's `completions`)"
                        .into(),
                )
            })?;
            let shard = Self::new(index, count).map_err(|e| {
                ShardError(format!(
                    "JOB_COMPLETION_INDEX={index} with --shards {count}: {}",
                    e.0
                ))
            })?;
            return Ok(Some((shard, ShardSource::Kubernetes)));
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let pairs: Vec<(String, String)> = pairs
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        move |name| {
            pairs
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| v.clone())
        }
    }

    #[test]
    fn shards_tile_the_runs_in_order() {
        for runs in [0, 1, 7, 10, 1000, 1001] {
            for count in 1..=9 {
                let ranges: Vec<_> = (0..count)
                    .map(|i| Shard::new(i, count).unwrap().runs(runs))
                    .collect();
                assert_eq!(ranges[0].start, 0);
                assert_eq!(ranges.last().unwrap().end, runs);
                assert!(ranges.windows(2).all(|w| w[0].end == w[1].start));
                let sizes: Vec<u64> = ranges.iter().map(|r| r.end - r.start).collect();
                assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
            }
        }
        let huge = Shard::new(3, 4).unwrap().runs(u64::MAX);
        assert_eq!(huge.end, u64::MAX, "no overflow");
    }

    #[test]
    fn parses_the_flag_and_names_what_is_wrong() {
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        for (text, says) in [
            ("4/4", "shard index 4 is out of range: allowed 0 to 3"),
            ("0/0", "at least 1"),
            ("1", "no `/`"),
            ("a/3", "I is not a whole number"),
            ("-1/3", "I is not a whole number"),
        ] {
            let err = Shard::parse(text).unwrap_err().to_string();
            assert!(err.contains(says) && err.contains(text), "{text}: {err}");
        }
    }

    #[test]
    fn slurm_arrays_count_from_their_minimum_in_steps() {
        let slurm = |id, min, count, step: Option<&str>| {
            let mut pairs = vec![
                ("SLURM_ARRAY_TASK_ID", id),
                ("SLURM_ARRAY_TASK_MIN", min),
                ("SLURM_ARRAY_TASK_COUNT", count),
            ];
            if let Some(step) = step {
                pairs.push(("SLURM_ARRAY_TASK_STEP", step));
            }
            Shard::from_env(env(&pairs), None)
        };
        let got = slurm("7", "5", "4", None).unwrap();
        assert_eq!(
            got,
            Some((Shard { index: 2, count: 4 }, ShardSource::Slurm))
        );
        let got = slurm("14", "10", "3", Some("2")).unwrap();
        assert_eq!(
            got,
            Some((Shard { index: 2, count: 3 }, ShardSource::Slurm))
        );
        let err = slurm("11", "10", "3", Some("2")).unwrap_err().to_string();
        assert!(err.contains("not MIN + k STEP"), "{err}");
        let err = slurm("9", "1", "3", None).unwrap_err().to_string();
        assert!(
            err.contains("out of range") && err.contains("--array=0-2"),
            "{err}"
        );
        let err = Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "0")]), None)
            .unwrap_err()
            .to_string();
        assert!(err.contains("SLURM_ARRAY_TASK_MIN is not"), "{err}");
        let pairs = [
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        let err = Shard::from_env(env(&pairs), Some(3))
            .unwrap_err()
            .to_string();
        assert!(err.contains("--shards 3 disagrees"), "{err}");
    }

    #[test]
    fn kubernetes_indexed_jobs_need_the_count() {
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert_eq!(
            Shard::from_env(&k8s, Some(8)).unwrap(),
            Some((Shard { index: 3, count: 8 }, ShardSource::Kubernetes))
        );
        let err = Shard::from_env(&k8s, None).unwrap_err().to_string();
        assert!(err.contains("pass --shards N"), "{err}");
        let err = Shard::from_env(&k8s, Some(3)).unwrap_err().to_string();
        assert!(
            err.contains("JOB_COMPLETION_INDEX=3") && err.contains("out of range"),
            "{err}"
        );
        let err = Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "x")]), Some(3))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("JOB_COMPLETION_INDEX=x: not a whole number"),
            "{err}"
        );
        assert_eq!(
            Shard::from_env(env(&[]), Some(3)).unwrap(),
            None,
            "no scheduler"
        );
    }
}
