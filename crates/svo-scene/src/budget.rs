//! The memory budget a scene is built within.
//!
//! Every scene source estimates what it will cost before it allocates (voxels listed, instances
//! expanded, bytes held while packing) and refuses with the figures when the estimate passes the
//! budget; the packer enforces the same budget as it writes grids ([`svo::PackOptions::max_bytes`])
//! and reports a refused allocation as an error, so no input makes svoray abort on memory. The
//! default budget is three quarters of the memory the system reports available.

use std::fmt;

/// Bytes a scene build may hold at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    /// The limit, in bytes.
    pub bytes: u64,
}

/// Bytes a `.vox` build holds per listed voxel at its peak, as estimated before building: the
/// listed voxel (16) and its Morton-coded copy (16), plus a margin for the packed output (5 to
/// 14 bytes per voxel on real scenes). Measured: a dense 512^3 model peaks at
/// 4.4 GB resident, 33 bytes per voxel. The packer enforces the budget itself as it writes, so
/// sparser scenes whose output costs more per voxel are still held to it.
pub const BUILD_BYTES_PER_VOXEL: u64 = 48;

/// Most model instances a scene graph may expand to.
pub const MAX_INSTANCES: u64 = 1 << 20;

/// The budget when the system's available memory cannot be read.
const FALLBACK_BYTES: u64 = 4 << 30;

impl Budget {
    /// Three quarters of the available memory (`MemAvailable` in `/proc/meminfo`), or 4 GiB where
    /// that cannot be read.
    pub fn machine_default() -> Self {
        let available = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
            m.lines()
                .find_map(|l| l.strip_prefix("MemAvailable:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
                .map(|kb| kb.saturating_mul(1024))
        });
        Budget { bytes: available.map_or(FALLBACK_BYTES, |b| b / 4 * 3) }
    }

    /// A budget of `bytes`.
    pub const fn bytes(bytes: u64) -> Self {
        Budget { bytes }
    }

    /// No limit but the system's.
    pub const fn unlimited() -> Self {
        Budget { bytes: u64::MAX }
    }

    /// `Err` with a message naming `what` and both figures when `needed` passes the budget.
    pub fn check(&self, needed: u64, what: impl FnOnce() -> String) -> Result<(), String> {
        if needed <= self.bytes {
            return Ok(());
        }
        Err(format!(
            "{} needs an estimated {}, over the memory budget of {} (--max-memory sets it; the default is 3/4 of the available memory)",
            what(),
            Bytes(needed),
            Bytes(self.bytes)
        ))
    }

    /// Packing options that hold the packer to this budget.
    pub fn pack_options(&self) -> svo::PackOptions {
        svo::PackOptions { max_bytes: self.bytes, ..Default::default() }
    }

    /// Parses `8G`, `512M`, `1.5GiB`, `100000000` (bytes) or `none`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let t = s.trim();
        if t.eq_ignore_ascii_case("none") || t.eq_ignore_ascii_case("unlimited") {
            return Ok(Budget::unlimited());
        }
        let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
        let (number, unit) = t.split_at(split);
        let scale: u64 = match unit.trim().to_ascii_lowercase().as_str() {
            "" | "b" => 1,
            "k" | "kb" | "kib" => 1 << 10,
            "m" | "mb" | "mib" => 1 << 20,
            "g" | "gb" | "gib" => 1 << 30,
            "t" | "tb" | "tib" => 1 << 40,
            _ => return Err(format!("'{s}' is not a memory size like 8G, 512M or none")),
        };
        match number.parse::<f64>() {
            Ok(n) if n.is_finite() && n > 0.0 && n * (scale as f64) < 1.8e19 => {
                Ok(Budget { bytes: (n * scale as f64) as u64 })
            }
            _ => Err(format!("'{s}' is not a memory size like 8G, 512M or none")),
        }
    }
}

impl Default for Budget {
    fn default() -> Self {
        Budget::machine_default()
    }
}

/// A byte count for people: `3.4 GB`, `512 MB`, `12 kB`.
#[derive(Clone, Copy, Debug)]
pub struct Bytes(pub u64);

impl fmt::Display for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = self.0 as f64;
        match self.0 {
            u64::MAX => write!(f, "unlimited"),
            n if n >= 1_000_000_000 => write!(f, "{:.1} GB", b / 1e9),
            n if n >= 1_000_000 => write!(f, "{:.0} MB", b / 1e6),
            n if n >= 1_000 => write!(f, "{:.0} kB", b / 1e3),
            n => write!(f, "{n} bytes"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_print() {
        assert_eq!(Budget::parse("8G").unwrap().bytes, 8 << 30);
        assert_eq!(Budget::parse("512 MiB").unwrap().bytes, 512 << 20);
        assert_eq!(Budget::parse("1.5g").unwrap().bytes, 3 << 29);
        assert_eq!(Budget::parse("1000").unwrap().bytes, 1000);
        assert_eq!(Budget::parse("none").unwrap(), Budget::unlimited());
        for bad in ["", "0", "-1G", "8Q", "nanG", "1e30T", "G"] {
            assert!(Budget::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(Bytes(3_400_000_000).to_string(), "3.4 GB");
        assert_eq!(Bytes(546_000_000).to_string(), "546 MB");
    }

    #[test]
    fn the_check_names_both_figures() {
        let b = Budget::bytes(1_000_000);
        assert!(b.check(1_000_000, || unreachable!()).is_ok());
        let e = b.check(2_000_000_000, || "this scene".into()).unwrap_err();
        assert!(e.contains("this scene") && e.contains("2.0 GB") && e.contains("1 MB"), "{e}");
        assert!(Budget::machine_default().bytes > 0);
    }
}
