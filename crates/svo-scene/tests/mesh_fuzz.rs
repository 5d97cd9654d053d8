//! Mutated mesh files: OBJ (with an MTL beside it), glTF and GLB, each mutated thousands of times
//! (numbers swapped for extremes, ranges cut, copied and inserted, bytes flipped, truncations),
//! parsed and voxelized. Every outcome must be a mesh or an error naming the file: a panic fails
//! the test and leaves the input in the temporary directory it names. `SVORAY_MESH_FUZZ=K`
//! runs K times as many inputs, from a seed of the clock (printed), for a longer hunt.

use std::path::{Path, PathBuf};
use svo_scene::Budget;
use svo_scene::mesh::Mesh;
use svo_scene::voxelize::{MeshOptions, voxelize};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const EXTREMES: [&str; 12] = [
    "nan",
    "inf",
    "-inf",
    "-1e39",
    "1e38",
    "4294967295",
    "4294967296",
    "-2147483649",
    "0",
    "-0",
    "1e-45",
    "99999999999999999999",
];

/// Where number-like runs of ASCII are (digits, signs, dots, exponents).
fn numbers(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() || b[i] == b'-' {
            let s = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || matches!(b[i], b'-' | b'+' | b'.')) {
                i += 1;
            }
            out.push((s, i));
        }
        i += 1;
    }
    out
}

fn mutate(seed: &[u8], nums: &[(usize, usize)], rng: &mut Rng) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = b.len().max(1);
        match rng.below(7) {
            0 | 1 if !nums.is_empty() => {
                // Swap a number of the seed (its position may have moved: clamp).
                let (s, e) = nums[rng.below(nums.len())];
                let (s, e) = (s.min(b.len()), e.min(b.len()));
                let x = EXTREMES[rng.below(EXTREMES.len())].as_bytes();
                b.splice(s..e, x.iter().copied());
            }
            2 => {
                let s = rng.below(len);
                let e = (s + rng.below(64)).min(b.len());
                b.drain(s.min(b.len())..e);
            }
            3 => {
                let s = rng.below(len).min(b.len());
                let e = (s + rng.below(256)).min(b.len());
                let copy = b[s..e].to_vec();
                let at = rng.below(len).min(b.len());
                b.splice(at..at, copy);
            }
            4 => {
                if !b.is_empty() {
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                }
            }
            5 => {
                if b.len() >= 4 {
                    // A u32 field of a binary file set to an extreme.
                    let i = rng.below(b.len() - 3);
                    let v = [0u32, 1, 0x7fff_ffff, 0xffff_ffff, 0x1000_0000][rng.below(5)];
                    b[i..i + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            _ => b.truncate(rng.below(len)),
        }
    }
    b
}

fn run(dir: &Path, name: &str, seed: &[u8], iterations: usize, rng: &mut Rng) {
    let path = dir.join(name);
    let nums = numbers(seed);
    let budget = Budget::bytes(256 << 20);
    for i in 0..iterations {
        let input = mutate(seed, &nums, rng);
        let outcome = std::panic::catch_unwind(|| {
            Mesh::from_bytes(&input, &path, &budget).and_then(|m| {
                voxelize(name.into(), &m, &MeshOptions { resolution: 24, ..Default::default() }, &budget).map(|_| ())
            })
        });
        match outcome {
            Ok(Ok(())) => {}
            Ok(Err(e)) => assert!(e.to_string().contains(name), "{name} #{i}: the error does not name the file: {e}"),
            Err(_) => {
                let kept = dir.join(format!("panic-{i}-{name}"));
                std::fs::write(&kept, &input).unwrap();
                panic!("{name} #{i} panicked; the input is {}", kept.display());
            }
        }
    }
}

#[test]
fn mutated_meshes_never_panic() {
    let dir: PathBuf = std::env::temp_dir().join(format!("svoray-mesh-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("m.mtl"),
        "newmtl a\nKd 1 0 0\nKe 0 0 0\nd 1\nNi 1.5\nPm 0.5\nPr 0.2\nmap_Kd tex.png\nnewmtl b\nKd 0 1 0\n",
    )
    .unwrap();
    image::RgbImage::from_pixel(2, 2, image::Rgb([9, 99, 199])).save(dir.join("tex.png")).unwrap();
    let rounds: usize = std::env::var("SVORAY_MESH_FUZZ").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let seed = if rounds > 1 {
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64 | 1
    } else {
        0x9e37_79b9_7f4a_7c15
    };
    eprintln!("mesh fuzz: {rounds} round(s), seed {seed:#x}");
    let mut rng = Rng(seed);
    let cube = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nvt 0 0\nvt 1 1\n\
        usemtl a\nf 1/1 4/2 3/1 2/2\nf 5/1 6/2 7/1 8/2\nusemtl b\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf -4 -8 -5 -1\n";
    run(&dir, "cube.obj", cube.as_bytes(), 3000 * rounds, &mut rng);
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/meshes/suzanne.obj");
    if let Ok(suzanne) = std::fs::read(&shared) {
        run(&dir, "suzanne.obj", &suzanne, 1000 * rounds, &mut rng);
    }
    let gltf = include_str!("data/mesh/quad.gltf");
    run(&dir, "quad.gltf", gltf.as_bytes(), 3000 * rounds, &mut rng);
    let glb = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mesh/quad.glb")).unwrap();
    run(&dir, "quad.glb", &glb, 3000 * rounds, &mut rng);
    std::fs::remove_dir_all(&dir).ok();
}
