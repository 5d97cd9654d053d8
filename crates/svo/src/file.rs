//! The octree file (`.svo`): the packed cells, little-endian, after a small versioned header, so
//! that the file is the GPU buffer and opening it is a memory map, not a build.
//!
//! Layout (all integers little-endian; `docs/FORMAT.md` has the table):
//!
//! | bytes | field |
//! |---|---|
//! | 0..8 | magic `SVORAY\x1a\n` |
//! | 8..12 | version, 1 |
//! | 12..16 | flags: bit 0 set for the shared-subtree form ([`crate::dag`]); other bits 0 |
//! | 16..20 | depth |
//! | 20..24 | header length `H`: where the cells start, a multiple of 64 |
//! | 24..36 | extent x, y, z in voxels |
//! | 36..40 | material count `M` (at most 253) |
//! | 40..48 | cell count `C` |
//! | 48..56 | voxel count |
//! | 56..64 | far pointer count |
//! | 64..72 | checksum of the cells' bytes ([`checksum`]) |
//! | 72..76 | name length `L` (at most 4096) |
//! | 76.. | `M` material records of five `f32` (the renderer's kind id and three parameters, then emission), then the name (UTF-8) |
//! | then 8 | checksum of every header byte before it |
//! | ..`H` | zeros |
//! | `H`..`H + 4C` | the cells |
//!
//! Opening checks the header (magic, version, checksum, sizes against the file's length): it
//! reads one page. [`open`] then checks the cells' structure ([`PackedOctree::validate`]'s rules,
//! one parallel pass over every page), so a truncated, corrupted or foreign file is an error;
//! [`open_deferred`] returns at once and leaves that to [`PackedOctree::check`], the cells taken
//! on trust meanwhile (every ray walk is safe on any cells; what walks the whole tree checks
//! first). The cells' checksum is checked by [`Opened::verify_cells`] on request. Writing goes to
//! a temporary file beside the target, synced, then renamed over it: the file appears whole or not
//! at all.

use crate::error::SvoError;
use crate::format::{CELLS_PER_GRID, MAX_GRIDS};
use crate::packed::{Cells, PackedOctree};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The magic bytes that open an octree file.
pub const MAGIC: [u8; 8] = *b"SVORAY\x1a\n";
/// The version this code writes and reads.
pub const VERSION: u32 = 1;
/// Most materials a file may list.
pub const MAX_FILE_MATERIALS: u32 = 253;
/// Longest scene name a file may hold, in bytes.
pub const MAX_NAME: u32 = 4096;
const FIXED: usize = 76;
/// The header flag of the shared-subtree form ([`crate::dag`]).
pub const FLAG_SHARED: u32 = 1;

/// What an octree file says besides its cells.
#[derive(Clone, Debug, PartialEq)]
pub struct FileMeta {
    /// The scene's declared extent in voxels.
    pub extent: [u32; 3],
    /// Material records: kind id, three parameters, emission (meaning is the scene crate's).
    pub materials: Vec<[f32; 5]>,
    /// The scene's name.
    pub name: String,
}

/// What went wrong reading or writing an octree file.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The system refused.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The bytes are not a valid octree file.
    #[error("{0}")]
    Invalid(String),
}

fn invalid<T>(problem: impl Into<String>) -> Result<T, FileError> {
    Err(FileError::Invalid(problem.into()))
}

/// A 64-bit checksum of `bytes`: 1 MiB chunks hashed in parallel (a multiply-rotate over 8-byte
/// words), their hashes combined in order. Not cryptographic; it catches corruption.
pub fn checksum(bytes: &[u8]) -> u64 {
    const K: u64 = 0x9e37_79b9_7f4a_7c15;
    let mix = |h: u64, w: u64| (h ^ w).wrapping_mul(K).rotate_left(29);
    let chunk = |c: &[u8]| {
        let mut h = c.len() as u64;
        let mut words = c.chunks_exact(8);
        for w in &mut words {
            h = mix(h, u64::from_le_bytes(w.try_into().unwrap()));
        }
        let mut tail = [0u8; 8];
        tail[..words.remainder().len()].copy_from_slice(words.remainder());
        mix(h, u64::from_le_bytes(tail))
    };
    let parts: Vec<u64> = bytes.par_chunks(1 << 20).map(chunk).collect();
    parts.iter().fold(bytes.len() as u64, |h, &p| mix(h, p))
}

fn cell_bytes(cells: &[u32]) -> std::borrow::Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        std::borrow::Cow::Borrowed(bytemuck::cast_slice(cells))
    } else {
        std::borrow::Cow::Owned(cells.iter().flat_map(|c| c.to_le_bytes()).collect())
    }
}

fn header(octree: &PackedOctree, meta: &FileMeta, body_sum: u64) -> Result<Vec<u8>, FileError> {
    if meta.materials.len() as u64 > u64::from(MAX_FILE_MATERIALS) {
        return invalid(format!("{} materials, more than a file holds ({MAX_FILE_MATERIALS})", meta.materials.len()));
    }
    if meta.name.len() as u64 > u64::from(MAX_NAME) {
        return invalid(format!("a name of {} bytes, longer than a file holds ({MAX_NAME})", meta.name.len()));
    }
    let mut h = Vec::with_capacity(256);
    h.extend(MAGIC);
    let fixed_len = FIXED + 20 * meta.materials.len() + meta.name.len() + 8;
    let header_len = fixed_len.div_ceil(64) * 64;
    for w in [
        VERSION,
        u32::from(octree.is_shared()) * FLAG_SHARED,
        octree.depth(),
        header_len as u32,
        meta.extent[0],
        meta.extent[1],
        meta.extent[2],
        meta.materials.len() as u32,
    ] {
        h.extend(w.to_le_bytes());
    }
    for w in [octree.cells().len() as u64, octree.voxel_count(), octree.far_pointer_count(), body_sum] {
        h.extend(w.to_le_bytes());
    }
    h.extend((meta.name.len() as u32).to_le_bytes());
    for m in &meta.materials {
        for f in m {
            h.extend(f.to_le_bytes());
        }
    }
    h.extend(meta.name.as_bytes());
    let sum = checksum(&h);
    h.extend(sum.to_le_bytes());
    h.resize(header_len, 0);
    Ok(h)
}

/// The temporary file a write goes to before it is renamed: beside `path`, named after it and
/// this process.
fn temporary(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `octree` and `meta` to `path` atomically (a temporary file beside it, synced, then
/// renamed); returns the bytes written.
pub fn write(path: &Path, octree: &PackedOctree, meta: &FileMeta) -> Result<u64, FileError> {
    // A file is written only from a valid octree (cells taken on trust are checked here).
    octree.check().map_err(|e| FileError::Invalid(format!("was not written: the octree is not valid ({e})")))?;
    let body = cell_bytes(octree.cells());
    let head = header(octree, meta, checksum(&body))?;
    let tmp = temporary(path);
    let result = (|| -> Result<(), FileError> {
        let mut f = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
        f.write_all(&head)?;
        f.write_all(&body)?;
        let f = f.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map(|()| (head.len() + body.len()) as u64)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// The header's fields, checked against themselves and the file's length.
struct Header {
    depth: u32,
    shared: bool,
    start: usize,
    cells: usize,
    voxels: u64,
    far_pointers: u64,
    body_sum: u64,
    meta: FileMeta,
}

fn parse_header(b: &[u8]) -> Result<Header, FileError> {
    if b.len() < 8 || b[..8] != MAGIC {
        return invalid("is not a svoray octree file (no SVORAY magic)");
    }
    if b.len() < FIXED {
        return invalid(format!("is truncated: {} bytes, shorter than the header", b.len()));
    }
    let version = u32_at(b, 8);
    if version != VERSION {
        return invalid(format!("is an octree file of version {version}; this svoray reads version {VERSION}"));
    }
    let flags = u32_at(b, 12);
    if flags & !FLAG_SHARED != 0 {
        return invalid(format!("has flags {flags:#x} this svoray does not know"));
    }
    let (depth, start, materials, name_len) = (u32_at(b, 16), u32_at(b, 20) as usize, u32_at(b, 36), u32_at(b, 72));
    if materials > MAX_FILE_MATERIALS || name_len > MAX_NAME {
        return invalid(format!("has a header that lists {materials} materials and a {name_len}-byte name (corrupt)"));
    }
    let end = FIXED + 20 * materials as usize + name_len as usize;
    if b.len() < end + 8 {
        return invalid(format!("is truncated: {} bytes, shorter than its header ({} bytes)", b.len(), end + 8));
    }
    if checksum(&b[..end]) != u64_at(b, end) {
        return invalid("has a header whose checksum does not match (corrupt)");
    }
    if start < end + 8 || !start.is_multiple_of(64) {
        return invalid(format!("says its cells start at byte {start}, inside its header or unaligned (corrupt)"));
    }
    let cells = u64_at(b, 40);
    let expected = (start as u64).saturating_add(cells.saturating_mul(4));
    if b.len() as u64 != expected {
        let how = if (b.len() as u64) < expected { "truncated" } else { "longer than its header says" };
        return invalid(format!("is {how}: {} bytes where its header says {expected}", b.len()));
    }
    let floats = |at: usize| -> [f32; 5] {
        std::array::from_fn(|i| f32::from_le_bytes(b[at + 4 * i..at + 4 * i + 4].try_into().unwrap()))
    };
    let meta = FileMeta {
        extent: [u32_at(b, 24), u32_at(b, 28), u32_at(b, 32)],
        materials: (0..materials as usize).map(|i| floats(FIXED + 20 * i)).collect(),
        name: String::from_utf8_lossy(&b[end - name_len as usize..end]).into_owned(),
    };
    Ok(Header {
        depth,
        shared: flags & FLAG_SHARED != 0,
        start,
        cells: cells as usize,
        voxels: u64_at(b, 48),
        far_pointers: u64_at(b, 56),
        body_sum: u64_at(b, 64),
        meta,
    })
}

/// An octree file, opened.
#[derive(Debug)]
pub struct Opened {
    /// The octree, its cells mapped from the file (copied on big-endian machines).
    pub octree: PackedOctree,
    /// What the header says besides.
    pub meta: FileMeta,
    body_sum: u64,
}

/// Opens an octree file by mapping it; checks the header and the cells' structure (which reads
/// every page: [`open_deferred`] returns before reading the cells).
pub fn open(path: &Path) -> Result<Opened, FileError> {
    let opened = map(path, true)?;
    opened.check()?;
    Ok(opened)
}

/// Opens an octree file by mapping it and checking its header, without reading its cells: the
/// pages come in as rays touch them. The octree is taken on trust ([`PackedOctree::is_checked`]
/// is false) until [`Opened::check`] or [`PackedOctree::check`]: every ray walk is safe on such
/// cells (a file that lies gives a wrong image, never a read outside the mapping or a walk
/// without end), and what walks the whole tree (a conversion, light injection, the voxel list,
/// writing it to a file) checks it first.
pub fn open_deferred(path: &Path) -> Result<Opened, FileError> {
    map(path, false)
}

fn map(path: &Path, populate: bool) -> Result<Opened, FileError> {
    // Checked before it is opened: opening a FIFO would block.
    if !std::fs::metadata(path)?.is_file() {
        return invalid("is not a regular file");
    }
    let file = std::fs::File::open(path)?;
    if !file.metadata()?.is_file() {
        return invalid("is not a regular file");
    }
    let mut options = memmap2::MmapOptions::new();
    if populate {
        options.populate();
    }
    // SAFETY: the mapping is read-only; svoray never writes a file it has mapped (writes go to a
    // temporary file and a rename, which leaves the mapped inode as it was). Another program
    // truncating the file while it is mapped would end the process with SIGBUS, as for any
    // mapped file.
    let map = unsafe { options.map(&file)? };
    let h = parse_header(&map)?;
    if let Err(e) = crate::octree::check_depth(h.depth) {
        return invalid(format!("has a header that says {e} (corrupt)"));
    }
    if h.cells < CELLS_PER_GRID || !h.cells.is_multiple_of(CELLS_PER_GRID) {
        return invalid(format!("holds {} cells, not a whole number of 9-cell grids (corrupt)", h.cells));
    }
    if (h.cells / CELLS_PER_GRID) as u64 > MAX_GRIDS {
        return invalid(format!("holds {} grids, more than 32-bit cell indices address (corrupt)", h.cells / 9));
    }
    let cells = if cfg!(target_endian = "little") {
        Cells::Mapped { map: std::sync::Arc::new(map), start: h.start, len: h.cells }
    } else {
        Cells::Owned(map[h.start..].chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect())
    };
    let octree = PackedOctree::from_unchecked(h.depth, cells, h.shared, h.voxels, h.far_pointers);
    Ok(Opened { octree, meta: h.meta, body_sum: h.body_sum })
}

impl Opened {
    /// Checks the cells' structure ([`PackedOctree::check`]: one parallel pass over every page)
    /// and that they hold the voxels and far pointers the header counts. Kept: a second call
    /// returns at once.
    pub fn check(&self) -> Result<(), FileError> {
        check(&self.octree)
    }

    /// Checks the cells against the header's checksum (reads every page of the file).
    pub fn verify_cells(&self) -> Result<(), FileError> {
        if checksum(&cell_bytes(self.octree.cells())) != self.body_sum {
            return invalid("holds cells whose checksum does not match its header (corrupt)");
        }
        Ok(())
    }
}

/// [`PackedOctree::check`] of an octree opened from a file, its failure said as the file's
/// problem.
pub fn check(octree: &PackedOctree) -> Result<(), FileError> {
    octree.check().map_err(|e| match e {
        SvoError::CountsDiffer { voxels, far_pointers, declared_voxels, declared_far_pointers } => {
            FileError::Invalid(format!(
                "holds {voxels} voxels and {far_pointers} far pointers where its header says \
                     {declared_voxels} and {declared_far_pointers} (corrupt)"
            ))
        }
        e => FileError::Invalid(format!("holds cells that are not a valid octree: {e}")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Voxel;

    fn scene() -> PackedOctree {
        let voxels = (0..400u32)
            .map(|i| ([i % 13, (i * 7) % 29, (i * 3) % 31], Voxel::new([i as u8, 7, 9], (i % 3) as u8).unwrap()));
        PackedOctree::from_voxels(5, voxels, Default::default()).unwrap()
    }

    fn meta() -> FileMeta {
        FileMeta {
            extent: [13, 29, 31],
            materials: vec![[0.0; 5], [2.0, 1.5, 0.0, 1.0, 0.0]],
            name: "test scene".into(),
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("svo-file-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn round_trip_maps_the_same_octree() {
        let d = scratch("trip");
        let path = d.join("a.svo");
        let tree = scene();
        let bytes = write(&path, &tree, &meta()).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().len(), bytes);
        let opened = open(&path).unwrap();
        assert!(opened.octree.is_mapped());
        assert_eq!(opened.octree, tree);
        assert_eq!(opened.octree.stats(), tree.stats());
        assert_eq!(opened.meta, meta());
        opened.verify_cells().unwrap();
        // Nothing left beside it.
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        std::fs::remove_dir_all(&d).ok();
    }

    /// The shared-subtree form keeps its flag, its cells and its voxel count (every copy), and
    /// a shared file whose flag is cleared (with its header checksum made to match) is refused
    /// by the plain form's structure check, not traced as a tree.
    #[test]
    fn the_shared_form_round_trips_and_its_flag_matters() {
        let d = scratch("dag");
        let path = d.join("dag.svo");
        let voxels = (0..4096u32).map(|i| ([i % 16, i / 16 % 16, i / 256], Voxel::rgb(9, 9, 9)));
        let plain = PackedOctree::from_voxels(5, voxels, Default::default()).unwrap();
        let dag = plain.to_dag(Default::default()).unwrap();
        assert!(dag.grid_count() < plain.grid_count());
        write(&path, &dag, &meta()).unwrap();
        let opened = open(&path).unwrap();
        assert!(opened.octree.is_shared());
        assert_eq!(opened.octree, dag);
        assert_eq!(opened.octree.voxel_count(), 4096);
        opened.verify_cells().unwrap();
        drop(opened);
        let mut b = std::fs::read(&path).unwrap();
        assert_eq!(u32_at(&b, 12), FLAG_SHARED);
        b[12] = 0;
        let end = FIXED + 20 * 2 + "test scene".len();
        let sum = checksum(&b[..end]);
        b[end..end + 8].copy_from_slice(&sum.to_le_bytes());
        std::fs::write(&path, &b).unwrap();
        let e = open(&path).unwrap_err().to_string();
        assert!(e.contains("plain format is a tree"), "{e}");
        b[12] = 4;
        let sum = checksum(&b[..end]);
        b[end..end + 8].copy_from_slice(&sum.to_le_bytes());
        std::fs::write(&path, &b).unwrap();
        assert!(open(&path).unwrap_err().to_string().contains("flags 0x4"));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn every_truncation_and_header_corruption_is_an_error() {
        let d = scratch("bad");
        let good = d.join("good.svo");
        write(&good, &scene(), &meta()).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let path = d.join("bad.svo");
        for cut in (0..256).chain((256..bytes.len()).step_by(13)) {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            assert!(open(&path).is_err(), "cut at {cut}");
        }
        let start = u32_at(&bytes, 20) as usize;
        for at in 0..start {
            let mut b = bytes.clone();
            b[at] ^= 0x10;
            std::fs::write(&path, &b).unwrap();
            // Bytes of the padding after the header's checksum are not covered.
            let end = FIXED + 20 * 2 + "test scene".len() + 8;
            assert_eq!(open(&path).is_err(), at < end, "byte {at} flipped");
        }
        // A flipped cell is either a structural error or a checksum mismatch, never a panic.
        for at in (start..bytes.len()).step_by(3) {
            let mut b = bytes.clone();
            b[at] ^= 0x41;
            std::fs::write(&path, &b).unwrap();
            if let Ok(o) = open(&path) {
                assert!(o.verify_cells().is_err(), "cell byte {at} flipped and not noticed");
            }
        }
        std::fs::write(&path, b"SVORAY\x1a\nthis is not it").unwrap();
        assert!(open(&path).is_err());
        let mut b = bytes.clone();
        b[8] = 2;
        std::fs::write(&path, &b).unwrap();
        assert!(open(&path).unwrap_err().to_string().contains("version 2"));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let d = scratch("atomic");
        let path = d.join("keep.svo");
        std::fs::write(&path, b"the user's file").unwrap();
        let mut m = meta();
        m.name = "x".repeat(MAX_NAME as usize + 1);
        assert!(write(&path, &scene(), &m).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"the user's file");
        assert!(write(&d.join("no/such/dir.svo"), &scene(), &meta()).is_err());
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn checksum_sees_every_byte() {
        let a = vec![7u8; 3 << 20];
        let s = checksum(&a);
        for at in [0, 1, (1 << 20) - 1, 1 << 20, (3 << 20) - 1] {
            let mut b = a.clone();
            b[at] ^= 1;
            assert_ne!(checksum(&b), s, "byte {at}");
        }
        assert_ne!(checksum(&a[..a.len() - 1]), s);
    }
}
