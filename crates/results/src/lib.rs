//! The results folder of eha-mc: what its files hold, how a campaign fills it, and how it is
//! read back.
//!
//! - [`schema`]: every column of `runs.parquet`, `scores.parquet`, `summary.parquet` and
//!   `trace.parquet`, defined once (name, kind, nullability, meaning and unit);
//!   [`tables`] builds the files' tables from run records through it, [`ResultFile`] reads
//!   columns back by it.
//! - [`CampaignFolder`]: the protocol of a campaign's folder. It is locked while a campaign
//!   writes it; runs are saved in chunks as they finish ([`chunks`]); a resume checks the
//!   saved chunks and sets damaged ones aside to be run again; when every chunk is there
//!   they are assembled into the results, `summary.parquet` last, whose presence means the
//!   folder is complete.
//! - [`results_folder`]: the folder `summary`, `tune` and `report` read, merging a folder of
//!   shards first after checking that they belong together.
//! - [`Analysis`]: what a campaign report says, as data.
//! - [`rare`]: the tables of a rare-event estimate (`eha-mc rare`).
//! - [`worst`]: the table of a worst-case search (`eha-mc worst-case`).
//! - [`sobol`]: the tables of a sensitivity study (`eha-mc sensitivity`).
//!
//! Parquet is eha-store's business: no polars type appears here.
//!
//! ```
//! use eha_campaign::{Campaign, execute};
//! use eha_results::{CampaignFolder, Existing, Opened, read_summary};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let text = r#"
//!     name = "demo"
//!     seed = 1
//!     runs = 6
//!     duration_s = 1.0
//!     [simulation]
//!     plant = "reduced"
//!     [fault.mix]
//!     none = 1.0
//!     jam = 1.0
//! "#;
//! let campaign = Campaign::parse(text, std::path::Path::new("demo.toml"))?;
//! let out = tempfile::tempdir()?;
//! let Opened::Ready(folder) =
//!     CampaignFolder::open(out.path(), &campaign, None, 0..campaign.runs, Existing::Refuse)?
//! else {
//!     unreachable!("a fresh folder holds no results");
//! };
//! let detectors = campaign.detectors()?;
//! for gap in folder.missing() {
//!     execute(&campaign, &detectors, gap, 4, |chunk| folder.write_chunk(chunk))?;
//! }
//! let rows = folder.assemble(&campaign)?;
//! folder.remove_chunks()?;
//! assert_eq!(rows[0].runs + rows[0].diverged, 6);
//! assert_eq!(read_summary(&out.path().join("summary.parquet"))?, rows);
//! # Ok(())
//! # }
//! ```

mod analysis;
mod assemble;
pub mod chunks;
mod error;
mod folder;
mod lock;
pub mod rare;
mod read;
pub mod schema;
mod shards;
pub mod sobol;
mod stopping;
pub mod tables;
pub mod worst;

pub use analysis::{Analysis, KindRow, PeakMax, TunedScore, spearman};
pub use assemble::{Assembly, Part, SavedChunk, assemble};
pub use error::ResultsError;
pub use folder::{CampaignFolder, Existing, Opened, RESULTS};
pub use lock::FolderLock;
pub use read::{ResultFile, Texts, read_summary};
pub use shards::{Merged, holds_parts, merge_shards, results_folder, shard_folders};
pub use stopping::{STOP_FILE, StopCounts, read_decision, write_decision};

/// The test campaign and its records, shared by the unit tests of several modules.
#[cfg(test)]
pub(crate) mod testing {
    use std::ops::Range;
    use std::path::{Path, PathBuf};

    use eha_campaign::{Campaign, RunRecord, execute};

    use crate::chunks::Expected;
    use crate::folder::{CampaignFolder, Existing, Opened};

    /// Short reduced-plant runs with faults of every kind and noise: fast, and every column
    /// has values and nulls.
    const SMALL: &str = r#"
        name = "small"
        seed = 3
        runs = 16
        duration_s = 2.0
        [simulation]
        plant = "reduced"
        [load]
        f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
        [sensor]
        sigma_y = { dist = "log_uniform", min = 1e-5, max = 1e-4 }
        [fault]
        onset_s = { dist = "uniform", min = 0.3, max = 1.2 }
        duration_s = 0.5
        [fault.mix]
        none = 1.0
        jam = 1.0
        friction = 1.0
        force = 1.0
        [decision]
        gammas = [1.0, 2.0]
        confirmations = [1, 5]
    "#;

    pub(crate) fn campaign() -> Campaign {
        Campaign::parse(SMALL, Path::new("small.toml")).unwrap()
    }

    pub(crate) fn records(campaign: &Campaign, ids: Range<u64>) -> Vec<RunRecord> {
        let detectors = campaign.detectors().unwrap();
        let mut all = Vec::new();
        execute(campaign, &detectors, ids, 64, |c| {
            all.extend_from_slice(c);
            Ok::<(), ()>(())
        })
        .unwrap();
        all
    }

    pub(crate) struct Fixture {
        pub dir: tempfile::TempDir,
        pub chunks: PathBuf,
        pub expected: Expected,
    }

    /// A folder of the test campaign with the chunks `ranges` saved.
    pub(crate) fn fixture(ranges: &[Range<u64>]) -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let c = campaign();
        let all = records(&c, 0..c.runs);
        let Opened::Ready(folder) =
            CampaignFolder::open(dir.path(), &c, None, 0..c.runs, Existing::Refuse).unwrap()
        else {
            panic!("a fresh folder")
        };
        for r in ranges {
            folder
                .write_chunk(&all[r.start as usize..r.end as usize])
                .unwrap();
        }
        let detectors = c.detectors().unwrap().names();
        Fixture {
            chunks: folder.chunks().to_path_buf(),
            expected: Expected::of(&c, &detectors, None),
            dir,
        }
    }
}
