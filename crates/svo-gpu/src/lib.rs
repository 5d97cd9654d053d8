//! # svo-gpu — the GPU side of svoray
//!
//! Will own the wgpu renderer: WGSL compute shaders in `shaders/` that trace the packed octree
//! exactly as `svo::traverse` does, their pipelines, and headless and window targets.
//!
//! So far it owns the WGSL copy of the packed format's constants,
//! `shaders/generated/format.wgsl`, which every shader includes. It is generated from
//! `svo::format` (run `cargo test -p svo-gpu` with `SVORAY_BLESS=1` to rewrite it), and a test
//! fails if it drifts from the Rust side or stops being valid WGSL.

/// The WGSL declarations of the packed format's constants, as checked in.
pub const FORMAT_WGSL: &str = include_str!("../shaders/generated/format.wgsl");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checked_in_constants_match_the_rust_format() {
        let generated = svo::format::wgsl_prelude();
        if std::env::var_os("SVORAY_BLESS").is_some() {
            let path = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/generated/format.wgsl");
            std::fs::write(path, &generated).unwrap();
            return;
        }
        assert_eq!(FORMAT_WGSL, generated, "shaders/generated/format.wgsl is stale: rerun with SVORAY_BLESS=1");
    }

    #[test]
    fn constants_are_valid_wgsl() {
        // A use of each constant, so that validation sees them all.
        let probe = format!(
            "{FORMAT_WGSL}\n@compute @workgroup_size(1) fn main() {{ let c = CELLS_PER_GRID + MIP_CELL + TYPE_SHIFT + \
             PAYLOAD_MASK + TYPE_EMPTY + TYPE_BRANCH + TYPE_FAR + TYPE_VOXEL_BASE + MAX_NEAR_OFFSET + MAX_DEPTH; }}\n"
        );
        let module = naga::front::wgsl::parse_str(&probe).expect("the constants parse as WGSL");
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .expect("the constants validate");
    }
}
