//! Hostile `.vox` files, built byte by byte: nesting that would overflow a recursive parser,
//! small files that expand to huge scenes, translations at the ends of `i32`, counts of
//! `u32::MAX`, and bytes that would drive a terminal. Each must give the right answer or an error
//! naming the problem, never a crash, an abort on memory, a hang or a silently wrong scene.

use std::io::Write;
use svo_scene::vox::parse_vox_with;
use svo_scene::{Budget, SceneError};

/// A chunk: id, content, children.
fn chunk(id: &[u8; 4], content: &[u8], children: &[u8]) -> Vec<u8> {
    let mut out = id.to_vec();
    out.extend_from_slice(&(content.len() as u32).to_le_bytes());
    out.extend_from_slice(&(children.len() as u32).to_le_bytes());
    out.extend_from_slice(content);
    out.extend_from_slice(children);
    out
}

/// A whole file of MAIN's children.
fn file(children: &[Vec<u8>]) -> Vec<u8> {
    let mut out = b"VOX ".to_vec();
    out.extend_from_slice(&150u32.to_le_bytes());
    out.extend(chunk(b"MAIN", &[], &children.concat()));
    out
}

fn u32s(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn string(s: &str) -> Vec<u8> {
    [u32s(&[s.len() as u32]), s.as_bytes().to_vec()].concat()
}

fn dict(pairs: &[(&str, &str)]) -> Vec<u8> {
    let mut out = u32s(&[pairs.len() as u32]);
    for (k, v) in pairs {
        out.extend(string(k));
        out.extend(string(v));
    }
    out
}

fn size(x: u32, y: u32, z: u32) -> Vec<u8> {
    chunk(b"SIZE", &u32s(&[x, y, z]), &[])
}

fn xyzi(voxels: &[[u8; 4]]) -> Vec<u8> {
    chunk(b"XYZI", &[u32s(&[voxels.len() as u32]), voxels.concat()].concat(), &[])
}

/// A model of `n` voxels in a row, `n` x 1 x 1.
fn row_model(n: u8) -> Vec<Vec<u8>> {
    vec![size(n.into(), 1, 1), xyzi(&(0..n).map(|x| [x, 0, 0, 1]).collect::<Vec<_>>())]
}

fn transform(id: u32, child: u32, t: Option<(i64, i64, i64)>) -> Vec<u8> {
    let frame = match t {
        Some((x, y, z)) => dict(&[("_t", &format!("{x} {y} {z}"))]),
        None => dict(&[]),
    };
    let content = [u32s(&[id]), dict(&[]), u32s(&[child, u32::MAX, 0, 1]), frame].concat();
    chunk(b"nTRN", &content, &[])
}

fn group(id: u32, children: &[u32]) -> Vec<u8> {
    chunk(b"nGRP", &[u32s(&[id]), dict(&[]), u32s(&[children.len() as u32]), u32s(children)].concat(), &[])
}

fn shape(id: u32, model: u32) -> Vec<u8> {
    chunk(b"nSHP", &[u32s(&[id]), dict(&[]), u32s(&[1, model]), dict(&[])].concat(), &[])
}

fn problem(r: Result<svo_scene::Scene, SceneError>) -> String {
    match r {
        Err(SceneError::Vox { file, problem }) => {
            assert_eq!(file, "hostile.vox");
            problem
        }
        Err(e) => panic!("unexpected error kind: {e}"),
        Ok(s) => panic!("loaded a scene of {} voxels, extent {}", s.octree.voxel_count(), s.extent),
    }
}

fn parse(bytes: &[u8], budget: Budget) -> Result<svo_scene::Scene, SceneError> {
    parse_vox_with(bytes, "hostile.vox", &budget)
}

const GIB: Budget = Budget::bytes(1 << 30);

#[test]
fn chunks_nested_ten_thousand_deep_do_not_overflow_the_stack() {
    // Each chunk's children hold the next one (dot_vox's parser recursed once per level).
    let mut nested = chunk(b"NEST", &[], &[]);
    for _ in 0..10_000 {
        nested = chunk(b"NEST", &[], &nested);
    }
    let mut children = row_model(3);
    children.push(nested);
    let s = parse(&file(&children), GIB).expect("unknown nested chunks are skipped");
    assert_eq!((s.octree.voxel_count(), s.extent.to_array()), (3, [3, 1, 1]));
}

#[test]
fn a_dense_chunk_that_inflates_past_the_budget_is_refused_before_inflating() {
    // 512^3 ones compress to ~130 kB.
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    let slab = vec![1u8; 512 * 512];
    for _ in 0..512 {
        z.write_all(&slab).unwrap();
    }
    let stream = z.finish().unwrap();
    assert!(stream.len() < 1 << 20, "a small file: {} bytes", stream.len());
    let tdcz = chunk(b"TDCZ", &[u32s(&[512, 512, 512]), stream].concat(), &[]);
    let p = problem(parse(&file(std::slice::from_ref(&tdcz)), Budget::bytes(64 << 20)));
    assert!(p.contains("512 x 512 x 512") && p.contains("134 MB") && p.contains("memory budget of 67 MB"), "{p}");
    // Found by the fuzzer: 51 copies of that chunk, each under a 512 MB budget alone, were all
    // inflated (6.8 GB). The budget covers them together: four fit exactly, the fifth is refused.
    let start = std::time::Instant::now();
    let p = problem(parse(&file(&vec![tdcz; 51]), Budget::bytes(512 << 20)));
    assert!(p.contains("after 536870912 bytes of earlier ones"), "{p}");
    assert!(start.elapsed().as_secs() < 10, "four inflated, not 51");
}

#[test]
fn a_graph_of_16_to_the_8_instances_is_counted_not_expanded() {
    // Root transform 0 -> group 1; groups on 8 levels, each with 16 edges to one transform of
    // the next level; the last level's transform holds a shape. 16^8 = 4.3e9 instances.
    let mut children = row_model(2);
    children.push(transform(0, 1, None));
    let mut id = 1;
    for _ in 0..8 {
        children.push(group(id, &[id + 1; 16]));
        children.push(transform(id + 1, id + 2, None));
        id += 2;
    }
    children.push(shape(id, 0));
    let bytes = file(&children);
    assert!(bytes.len() < 2000, "{} bytes", bytes.len());
    let start = std::time::Instant::now();
    let p = problem(parse(&bytes, GIB));
    assert!(p.contains("4294967296 model instances"), "{p}");
    assert!(start.elapsed().as_secs() < 5, "counted, not walked");
}

#[test]
fn many_instances_of_a_large_model_are_refused_with_their_cost() {
    // One group with 15,000 children, each a transform of the same 16^3 model: 61 M voxels.
    let full: Vec<[u8; 4]> =
        (0..16u8).flat_map(|z| (0..16u8).flat_map(move |y| (0..16u8).map(move |x| [x, y, z, 1]))).collect();
    let mut children = vec![size(16, 16, 16), xyzi(&full), transform(0, 1, None)];
    let kids: Vec<u32> = (0..15_000).map(|i| 2 + 2 * i).collect();
    children.push(group(1, &kids));
    for (i, &k) in kids.iter().enumerate() {
        children.push(transform(k, k + 1, Some((16 * (i as i64 % 100), 16 * (i as i64 / 100), 0))));
        children.push(shape(k + 1, 0));
    }
    let p = problem(parse(&file(&children), GIB));
    assert!(p.contains("61440000 voxels") && p.contains("15000 model instances") && p.contains("2.9 GB"), "{p}");
}

#[test]
fn a_translation_at_i32_max_places_the_model_exactly() {
    let mut children = row_model(4);
    children.extend([transform(0, 1, Some((i32::MAX.into(), 0, 0))), shape(1, 0)]);
    let s = parse(&file(&children), GIB).unwrap();
    // Once the placement wrapped: an extent of 4294967294 x 1 x 1 and an empty image.
    assert_eq!(s.extent.to_array(), [4, 1, 1]);
    assert_eq!(s.octree.voxel_count(), 4);
    assert!((0..4).all(|x| s.octree.get(x, 0, 0).is_some()));
}

#[test]
fn instances_at_both_ends_of_i32_are_too_wide_not_out_of_the_cube() {
    let mut children = row_model(4);
    children.extend([
        transform(0, 1, None),
        group(1, &[2, 4]),
        transform(2, 3, Some((i32::MIN.into(), 0, 0))),
        shape(3, 0),
        transform(4, 5, Some((i32::MAX.into(), 0, 0))),
        shape(5, 0),
    ]);
    let p = problem(parse(&file(&children), GIB));
    assert!(p.contains("spans 4294967299 x 1 x 1") && p.contains("largest octree"), "{p}");
}

#[test]
fn translations_summed_down_a_deep_graph_do_not_overflow() {
    // 30 nested transforms of (i32::MAX, i32::MIN, 0) each: 6.4e10 along x and -y, held exactly.
    let mut children = row_model(1);
    for i in 0..30u32 {
        children.push(transform(2 * i, 2 * i + 1, Some((i32::MAX.into(), i32::MIN.into(), 0))));
        children.push(group(2 * i + 1, &[2 * i + 2]));
    }
    children.push(shape(60, 0));
    let s = parse(&file(&children), GIB).unwrap();
    assert_eq!((s.extent.to_array(), s.octree.voxel_count()), ([1, 1, 1], 1));
}

#[test]
fn counts_and_sizes_of_u32_max_are_errors() {
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (file(&[size(u32::MAX, 1, 1)]), "absurd model size"),
        (file(&[size(2, 2, 2), chunk(b"XYZI", &u32s(&[u32::MAX, 0]), &[])]), "claims 4294967295 voxels"),
        (file(&[chunk(b"TDCZ", &u32s(&[u32::MAX, u32::MAX, u32::MAX]), &[])]), "absurd size"),
        (file(&[[row_model(1).concat(), transform(0, 1, None)].concat(), group(1, &[])]), ""),
    ];
    for (bytes, needle) in cases {
        let r = parse(&bytes, GIB);
        if needle.is_empty() {
            // An empty group: a valid, empty scene.
            assert_eq!(r.unwrap().octree.voxel_count(), 0);
        } else {
            let p = problem(r);
            assert!(p.contains(needle), "{p}");
        }
    }
    // A group claiming u32::MAX children, a chunk claiming u32::MAX bytes.
    let mut g = group(1, &[]);
    let at = g.len() - 4;
    g[at..].copy_from_slice(&u32::MAX.to_le_bytes());
    let mut children = row_model(1);
    children.extend([transform(0, 1, None), g]);
    problem(parse(&file(&children), GIB));
    let mut bytes = file(&row_model(1));
    // The last chunk is XYZI (20 bytes): its content size.
    let at = bytes.len() - 20 + 4;
    bytes[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(problem(parse(&bytes, GIB)).contains("truncated"));
}

#[test]
fn chunk_ids_are_printed_escaped() {
    // A chunk named ESC [ 2 J (clear screen) that claims more bytes than the file has.
    let mut bad = chunk(b"\x1b[2J", &[1, 2, 3], &[]);
    bad[4..8].copy_from_slice(&1000u32.to_le_bytes());
    let mut bytes = file(&row_model(1));
    // MAIN's declared children size must cover the bad chunk's header.
    bytes.extend_from_slice(&bad);
    let main_children = (bytes.len() - 20) as u32;
    bytes[16..20].copy_from_slice(&main_children.to_le_bytes());
    let p = problem(parse(&bytes, GIB));
    assert!(p.contains("\\x1b[2J") && !p.contains('\x1b'), "{p:?}");
}

/// Every input that ever broke the loader (the cases above as files, and whatever the fuzzer
/// finds: `examples/fuzz.rs`) is kept in `tests/data/fuzz/` and must load or fail cleanly within
/// a 256 MB budget: no panic, an error naming the file, no control characters in the message.
#[test]
fn the_regression_corpus_loads_or_fails_cleanly() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.retain(|p| p.extension().is_some_and(|e| e == "vox"));
    files.sort();
    assert!(files.len() >= 6, "the corpus holds the issue's cases: {files:?}");
    for f in files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&f).unwrap();
        let r = std::panic::catch_unwind(|| parse_vox_with(&bytes, "hostile.vox", &Budget::bytes(256 << 20)))
            .unwrap_or_else(|_| panic!("{name} panicked"));
        let outcome = match r {
            Ok(s) => format!("ok {} voxels, extent {}", s.octree.voxel_count(), s.extent),
            Err(e) => {
                let p = problem(Err(e));
                assert!(!p.chars().any(char::is_control), "{name}: raw bytes in {p:?}");
                p
            }
        };
        let expected = match name.as_str() {
            "nested-10000-deep.vox" => "ok 3 voxels, extent [3, 1, 1]",
            "tdcz-512-cubed.vox" => "memory budget",
            "graph-16-pow-8-instances.vox" => "4294967296 model instances",
            "translate-i32-max.vox" => "ok 4 voxels, extent [4, 1, 1]",
            "translate-both-ends.vox" => "largest octree",
            "escape-in-chunk-id.vox" => "\\x1b[2J",
            _ => "",
        };
        assert!(outcome.contains(expected), "{name}: {outcome}");
    }
}
