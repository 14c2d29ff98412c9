//! Every invalid value of a configuration, an airframe or a scenario, found
//! in one pass and named by its path (`tracking.ke1.roll`,
//! `inertia.mass`): a caller fixing a file wants all its mistakes at once,
//! not one per attempt. The checks and their wording live here once, for
//! this crate's validation and for the simulator's files.

use crate::config::{Axes, Range, SurfaceLimits};
use crate::error::{Error, FieldViolation, Result, join_path, number};

#[derive(Debug, Default)]
pub struct Violations {
    list: Vec<FieldViolation>,
}

impl Violations {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn fail(&mut self, path: impl Into<String>, what: impl Into<String>) {
        self.list.push(FieldViolation::new(path, what));
    }

    /// Whether `v` is finite (a violation at `path` if not).
    pub fn finite(&mut self, path: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(path, format!("must be finite, got {}", number(v)));
            false
        }
    }

    pub fn positive(&mut self, path: &str, v: f64) {
        if self.finite(path, v) && v <= 0.0 {
            self.fail(path, format!("must be > 0, got {}", number(v)));
        }
    }

    pub fn non_negative(&mut self, path: &str, v: f64) {
        if self.finite(path, v) && v < 0.0 {
            self.fail(path, format!("must be >= 0, got {}", number(v)));
        }
    }

    /// `lo <= v <= hi`.
    pub fn between(&mut self, path: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(path, v) && !(lo..=hi).contains(&v) {
            self.fail(path, format!("must be in [{lo}, {hi}], got {}", number(v)));
        }
    }

    /// `|v| < bound`.
    pub fn within(&mut self, path: &str, v: f64, bound: f64) {
        if self.finite(path, v) && v.abs() >= bound {
            self.fail(
                path,
                format!("must be within +/-{bound}, got {}", number(v)),
            );
        }
    }

    /// Every component of a vector finite, reported once for the vector.
    pub fn finite_components(&mut self, path: &str, v: impl IntoIterator<Item = f64>) -> bool {
        let ok = v.into_iter().all(f64::is_finite);
        if !ok {
            self.fail(path, "every component must be finite");
        }
        ok
    }

    /// `check` on each axis of `a`, at `prefix.roll`, `prefix.pitch`, `prefix.yaw`.
    pub fn axes(&mut self, prefix: &str, a: &Axes, check: fn(&mut Self, &str, f64)) {
        check(self, &join_path(prefix, "roll"), a.roll);
        check(self, &join_path(prefix, "pitch"), a.pitch);
        check(self, &join_path(prefix, "yaw"), a.yaw);
    }

    /// Finite bounds with `min < max`; whether the range is usable.
    pub fn range(&mut self, prefix: &str, r: &Range) -> bool {
        let ok = self.finite(&join_path(prefix, "min"), r.min)
            & self.finite(&join_path(prefix, "max"), r.max);
        if ok && r.min >= r.max {
            self.fail(
                join_path(prefix, "max"),
                format!("must exceed min ({} >= {})", number(r.min), number(r.max)),
            );
            return false;
        }
        ok
    }

    /// Each surface's range, with zero deflection strictly inside it (trim
    /// is zero deflection, and the saturation is measured from it).
    pub fn surfaces(&mut self, prefix: &str, s: &SurfaceLimits) {
        for (name, r) in [
            ("aileron", &s.aileron),
            ("elevator", &s.elevator),
            ("rudder", &s.rudder),
        ] {
            let path = join_path(prefix, name);
            if self.range(&path, r) && (r.min >= 0.0 || r.max <= 0.0) {
                self.fail(
                    path,
                    format!(
                        "must contain zero deflection strictly inside, got [{}, {}]",
                        number(r.min),
                        number(r.max)
                    ),
                );
            }
        }
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    pub fn extend(&mut self, more: impl IntoIterator<Item = FieldViolation>) {
        self.list.extend(more);
    }

    pub fn into_vec(self) -> Vec<FieldViolation> {
        self.list
    }

    /// `Ok` when nothing was found, else INVALID_ARGUMENT with every violation.
    pub fn into_result(self) -> Result<()> {
        if self.list.is_empty() {
            Ok(())
        } else {
            Err(Error::InvalidArgument(self.list))
        }
    }
}
