//! `[detectors]` as written and as resolved: the built-ins' scalar settings, the `builtin`
//! list, and the user detectors `[detectors.NAME]` beside them.
//!
//! serde cannot read this table by derive alone: the sub-tables would need `flatten`, which
//! silently turns `deny_unknown_fields` off, so a misspelt `k_ff = 20.0` would pass, or fail
//! as a malformed detector. The hand-written visitor reads the scalars by name, takes every
//! other key that holds a table as a user detector (in file order), and refuses any other
//! key by name.
//!
//! Resolving ([`user_detectors`]) checks every user detector, reads the ones given by `file`
//! and writes their matrices back inline, so that the resolved campaign (copied into every
//! output folder) reproduces them without the file.

use std::fmt;
use std::path::{Path, PathBuf};

use eha_detect::{DetectError, Hold, StateSpace};
use eha_plant::Params;
use eha_sim::{
    BUILTINS, Builtin, DetectorName, DetectorSettings, TimeBase, UserDetector, default_builtins,
};
use nalgebra::DMatrix;
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::ser::{SerializeMap, Serializer};
use serde::{Deserialize, Serialize};

use crate::spec::{DetectorsSpec, UserDetectorSpec};

/// The scalar keys of `[detectors]`, for messages.
const SCALAR_KEYS: &str =
    "`k_f`, `w_f`, `rho_reduced`, `rho_full`, `q_x`, `q_v`, `q_d`, `r_y`, `builtin` and `hold`";

impl<'de> Deserialize<'de> for DetectorsSpec {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_map(DetectorsVisitor)
    }
}

struct DetectorsVisitor;

impl<'de> Visitor<'de> for DetectorsVisitor {
    type Value = DetectorsSpec;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("the table [detectors]")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<DetectorsSpec, A::Error> {
        let mut spec = DetectorsSpec::default();
        while let Some(key) = map.next_key::<String>()? {
            match key.as_str() {
                "k_f" => spec.k_f = map.next_value()?,
                "w_f" => spec.w_f = Some(map.next_value()?),
                "rho_reduced" => spec.rho_reduced = Some(map.next_value()?),
                "rho_full" => spec.rho_full = Some(map.next_value()?),
                "q_x" => spec.q_x = map.next_value()?,
                "q_v" => spec.q_v = map.next_value()?,
                "q_d" => spec.q_d = map.next_value()?,
                "r_y" => spec.r_y = map.next_value()?,
                "builtin" => spec.builtin = Some(map.next_value()?),
                "hold" => spec.hold = Some(map.next_value()?),
                _ => {
                    let value: toml::Value = map.next_value()?;
                    if !value.is_table() {
                        return Err(de::Error::custom(format!(
                            "unknown key `detectors.{key}`: the keys of [detectors] are \
                             {SCALAR_KEYS}; a user detector is a table [detectors.NAME]"
                        )));
                    }
                    let user: UserDetectorSpec = value
                        .try_into()
                        .map_err(|e| de::Error::custom(format!("detectors.{key}: {e}")))?;
                    spec.user.push((key, user));
                }
            }
        }
        Ok(spec)
    }
}

impl Serialize for DetectorsSpec {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(None)?;
        map.serialize_entry("k_f", &self.k_f)?;
        if let Some(w_f) = self.w_f {
            map.serialize_entry("w_f", &w_f)?;
        }
        if let Some(rho) = self.rho_reduced {
            map.serialize_entry("rho_reduced", &rho)?;
        }
        if let Some(rho) = self.rho_full {
            map.serialize_entry("rho_full", &rho)?;
        }
        map.serialize_entry("q_x", &self.q_x)?;
        map.serialize_entry("q_v", &self.q_v)?;
        map.serialize_entry("q_d", &self.q_d)?;
        map.serialize_entry("r_y", &self.r_y)?;
        if let Some(builtin) = &self.builtin {
            map.serialize_entry("builtin", builtin)?;
        }
        if let Some(hold) = &self.hold {
            map.serialize_entry("hold", hold)?;
        }
        for (name, user) in &self.user {
            map.serialize_entry(name, user)?;
        }
        map.end()
    }
}

/// A problem with `[detectors]`: the key at fault (`detectors.mine.b`) and what is wrong.
pub(crate) type KeyError = (String, String);

/// The built-ins `spec.builtin` selects, checked: each known, none twice. A list equal to
/// the default ([`eha_sim::DEFAULT_BUILTINS`], in order) is written back as absent, so that
/// a campaign file that spells the default out resolves to the same campaign (and the same
/// outputs) as one that leaves it out.
pub(crate) fn builtins(spec: &mut DetectorsSpec) -> Result<Vec<&'static Builtin>, KeyError> {
    let Some(list) = &spec.builtin else {
        return Ok(default_builtins());
    };
    let key = || "detectors.builtin".to_owned();
    let mut chosen: Vec<&'static Builtin> = Vec::with_capacity(list.len());
    for name in list {
        let builtin = Builtin::find(name).ok_or_else(|| {
            let known: Vec<String> = BUILTINS.iter().map(|b| format!("`{}`", b.name)).collect();
            (
                key(),
                format!(
                    "unknown built-in `{name}` (built-ins: {})",
                    known.join(", ")
                ),
            )
        })?;
        if chosen.contains(&builtin) {
            return Err((key(), format!("`{name}` is listed twice")));
        }
        chosen.push(builtin);
    }
    if chosen == default_builtins() {
        spec.builtin = None;
    }
    Ok(chosen)
}

/// The hold `spec.hold` names, checked. The default written out (`"zoh"`) is written back as
/// absent, so that a campaign file that spells it out resolves to the same campaign (and the
/// same outputs) as one that leaves it out.
pub(crate) fn hold(spec: &mut DetectorsSpec) -> Result<Hold, KeyError> {
    let Some(name) = &spec.hold else {
        return Ok(Hold::default());
    };
    let hold = Hold::from_name(name).ok_or_else(|| {
        (
            "detectors.hold".to_owned(),
            format!(
                "`{name}`: allowed `zoh` (zero-order hold, the spec's reference and the default) \
                 or `foh` (first-order hold)"
            ),
        )
    })?;
    if hold == Hold::default() {
        spec.hold = None;
    }
    Ok(hold)
}

/// The orders of `M(s)` that `spec` sets for the full-order generators (`rho_reduced`,
/// `rho_full`), checked by designing each on `nominal` at `t_s`: its generator must be scored,
/// `rho` at least its design model's relative degree, the filter within the kernel's states.
/// An order equal to the default (the relative degree) is written back as absent, in `spec`
/// and `settings`, so that spelling it out resolves to the same campaign.
pub(crate) fn orders_of_m(
    spec: &mut DetectorsSpec,
    settings: &mut DetectorSettings,
    nominal: &Params,
    t_s: f64,
) -> Result<(), KeyError> {
    type Slot<T> = fn(&mut T) -> &mut Option<usize>;
    let orders: [(&str, &str, Slot<DetectorsSpec>, Slot<DetectorSettings>); 2] = [
        (
            "rho_reduced",
            "eq10_reduced",
            |s| &mut s.rho_reduced,
            |s| &mut s.rho_reduced,
        ),
        (
            "rho_full",
            "eq10_full",
            |s| &mut s.rho_full,
            |s| &mut s.rho_full,
        ),
    ];
    for (key, builtin, in_spec, in_settings) in orders {
        let key = format!("detectors.{key}");
        let Some(rho) = *in_settings(settings) else {
            continue;
        };
        let b = Builtin::find(builtin).expect("a built-in");
        if !settings.builtin.contains(&b) {
            return Err((
                key,
                format!(
                    "sets the order of M(s) of `{builtin}`, which is not scored: add it to \
                     `detectors.builtin`, or remove this key"
                ),
            ));
        }
        let designed = b.design(nominal, settings, t_s).map_err(|e| {
            let why = match e {
                DetectError::RhoTooSmall {
                    relative_degree, ..
                } => format!(
                    "{rho} is below the relative degree {relative_degree} of `{builtin}`'s design \
                     model: M G^dagger would not be proper; give at least {relative_degree}"
                ),
                other => format!("{rho}: {other}"),
            };
            (key.clone(), why)
        })?;
        let mut default = settings.clone();
        *in_settings(&mut default) = None;
        if b.design(nominal, &default, t_s)
            .is_ok_and(|d| d == designed)
        {
            *settings = default;
            *in_spec(spec) = None;
        }
    }
    Ok(())
}

/// Every user detector of `spec`, checked at sample period `t_s` with `hold`; those given by
/// `file` (relative to `dir`) are read and written back into `spec` inline.
pub(crate) fn user_detectors(
    spec: &mut DetectorsSpec,
    dir: &Path,
    t_s: f64,
    hold: Hold,
) -> Result<Vec<UserDetector>, KeyError> {
    let mut users = Vec::with_capacity(spec.user.len());
    for (name, user) in &mut spec.user {
        let key = format!("detectors.{name}");
        let detector_name = DetectorName::new(name).map_err(|m| (key.clone(), m))?;
        if let Some(b) = detector_name.builtin() {
            return Err((
                key,
                format!(
                    "`{name}` is the name of a built-in detector ({}); give yours another name",
                    b.label
                ),
            ));
        }
        let mut from = None;
        if let Some(file) = &user.file {
            if user.time.is_some()
                || user.a.is_some()
                || user.b.is_some()
                || user.c.is_some()
                || user.d.is_some()
            {
                return Err((
                    format!("{key}.file"),
                    "give either `file` or `time` and the matrices `a`, `b`, `c`, `d`, not both"
                        .into(),
                ));
            }
            let path = dir.join(file);
            *user = read_file(&path).map_err(|m| (format!("{key}.file"), m))?;
            from = Some(path);
        }
        let in_file = |m: String| match &from {
            Some(p) => format!("{m} (in {})", p.display()),
            None => m,
        };
        let detector = user_detector(detector_name, user, t_s, hold)
            .map_err(|(sub, m)| (format!("{key}{sub}"), in_file(m)))?;
        users.push(detector);
    }
    Ok(users)
}

/// A detector file's keys (`time`, `a`, `b`, `c`, `d`), by its extension `.json` or `.toml`.
fn read_file(path: &Path) -> Result<UserDetectorSpec, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let parsed = match path.extension().and_then(|e| e.to_str()) {
        Some("json") => serde_json::from_str::<UserDetectorSpec>(&text).map_err(|e| e.to_string()),
        Some("toml") => toml::from_str::<UserDetectorSpec>(&text).map_err(|e| e.to_string()),
        _ => Err("the file must end in `.json` or `.toml`".into()),
    };
    let spec = parsed.map_err(|m| format!("{}: {m}", path.display()))?;
    if spec.file.is_some() {
        return Err(format!(
            "{}: a detector file holds `time` and the matrices, not another `file`",
            path.display()
        ));
    }
    Ok(spec)
}

/// One user detector from its keys; an error names the key below `detectors.NAME` (`.b`, or
/// empty for the detector as a whole).
fn user_detector(
    name: DetectorName,
    spec: &UserDetectorSpec,
    t_s: f64,
    hold: Hold,
) -> Result<UserDetector, KeyError> {
    let time = match spec.time.as_deref() {
        Some("discrete") => TimeBase::Discrete,
        Some("continuous") => TimeBase::Continuous,
        Some(other) => {
            return Err((
                ".time".into(),
                format!("`{other}`: allowed `discrete` (at the campaign's T_s) or `continuous`"),
            ));
        }
        None => {
            return Err((
                ".time".into(),
                "missing: give `time = \"discrete\"` or `\"continuous\"` (or `file`)".into(),
            ));
        }
    };
    let a = matrix("a", &spec.a, None)?;
    let n = a.nrows();
    let filter = StateSpace {
        b: matrix("b", &spec.b, (n == 0).then_some(2))?,
        c: matrix("c", &spec.c, None)?,
        d: matrix("d", &spec.d, None)?,
        a,
    };
    let detector = UserDetector { name, time, filter };
    // The checks of the kernel itself: shapes, order, stability (after the hold).
    detector
        .detector(t_s, hold)
        .map_err(|e| detect_error(e, time, t_s))?;
    Ok(detector)
}

/// A matrix from its rows, checked rectangular and finite. No rows is a matrix with no rows
/// and `empty_cols` columns (`b = []` for a filter without states).
fn matrix(
    key: &'static str,
    rows: &Option<Vec<Vec<f64>>>,
    empty_cols: Option<usize>,
) -> Result<DMatrix<f64>, KeyError> {
    let err = |m: String| (format!(".{key}"), m);
    let rows = rows
        .as_deref()
        .ok_or_else(|| err("missing: give it as an array of rows".into()))?;
    let cols = rows.first().map_or(empty_cols.unwrap_or(0), Vec::len);
    for (i, row) in rows.iter().enumerate() {
        if row.len() != cols {
            return Err(err(format!(
                "row {} has {} entries where row 1 has {cols}: give a rectangular array of rows",
                i + 1,
                row.len()
            )));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(err(format!(
                "entry ({}, {}) is {}: every entry must be finite",
                i + 1,
                j + 1,
                row[j]
            )));
        }
    }
    Ok(DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j]))
}

/// The kernel's refusal, as a key below `detectors.NAME` and a message.
fn detect_error(e: DetectError, time: TimeBase, t_s: f64) -> KeyError {
    match e {
        DetectError::Shape { name, .. } | DetectError::NonFinite { name } => {
            let text = e.to_string();
            let message = text.strip_prefix(name).unwrap_or(&text).trim_start();
            (format!(".{name}"), message.to_owned())
        }
        DetectError::TooManyStates { .. } => (".a".into(), e.to_string()),
        DetectError::Unstable { .. } if time == TimeBase::Continuous => (
            String::new(),
            format!(
                "{e} (after discretisation at T_s = {t_s} s, the same for either hold: a continuous A needs every eigenvalue in the open left half-plane)"
            ),
        ),
        _ => (String::new(), e.to_string()),
    }
}

/// Where a campaign file's detector files are looked up: beside it.
pub(crate) fn campaign_dir(path: &Path) -> PathBuf {
    path.parent().map_or_else(PathBuf::new, Path::to_path_buf)
}

#[cfg(test)]
#[path = "detectors_spec_tests.rs"]
mod tests;
