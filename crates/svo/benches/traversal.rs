//! Traversal speed in rays per second (criterion's "elem/s"): the fixed-point walk against the
//! float walk and the SIMD batch walk, on coherent camera rays and on random rays, over a 256^3
//! procedural terrain as the builders write it; `+skips`: the same walks over the same tree with
//! its empty cells' skip codes (`PackedOctree::with_skips`, as every scene svoray loads has them).
//!
//! Run with `cargo bench -p svo --bench traversal`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use svo::glam::Vec3;
use svo::{PackOptions, PackedOctree, Ray, Span, Voxel, morton};

const DEPTH: u32 = 8;
const N: u32 = 1 << DEPTH;

/// Rolling hills with overhanging arches: a height field plus a band of spheres.
fn terrain() -> PackedOctree {
    let mut voxels = Vec::new();
    for y in 0..N {
        for x in 0..N {
            let (fx, fy) = (x as f32 / N as f32, y as f32 / N as f32);
            let h = (40.0 + 30.0 * (fx * 9.0).sin() * (fy * 7.0).cos() + 15.0 * (fx * 23.0 + fy * 17.0).sin()) as u32;
            for z in 0..h.min(N) {
                let c = (z * 255 / N) as u8;
                voxels.push(([x, y, z], Voxel::rgb(c, 200 - c / 2, 90)));
            }
        }
    }
    for i in 0..12u32 {
        let c = Vec3::new((i * 37 % N) as f32, (i * 91 % N) as f32, 110.0 + (i * 13 % 40) as f32);
        let r = 6.0 + (i % 5) as f32 * 3.0;
        for z in (c.z - r) as u32..(c.z + r) as u32 {
            for y in (c.y - r).max(0.0) as u32..((c.y + r) as u32).min(N) {
                for x in (c.x - r).max(0.0) as u32..((c.x + r) as u32).min(N) {
                    if Vec3::new(x as f32, y as f32, z as f32).distance(c) < r {
                        voxels.push(([x, y, z], Voxel::rgb(220, 60, 60)));
                    }
                }
            }
        }
    }
    voxels.sort_by_key(|&([x, y, z], _)| morton::encode(x, y, z));
    PackedOctree::from_voxels(DEPTH, voxels, PackOptions::default()).unwrap()
}

/// A 256x256 pinhole camera looking down at the terrain from outside the cube.
fn camera_rays() -> Vec<Ray> {
    let eye = Vec3::new(-120.0, -90.0, 260.0);
    let target = Vec3::new(128.0, 128.0, 40.0);
    let fwd = (target - eye).normalize();
    let right = fwd.cross(Vec3::Z).normalize();
    let up = right.cross(fwd);
    let half = (45f32.to_radians() / 2.0).tan();
    let mut rays = Vec::new();
    for j in 0..256 {
        for i in 0..256 {
            let u = ((i as f32 + 0.5) / 128.0 - 1.0) * half;
            let v = (1.0 - (j as f32 + 0.5) / 128.0) * half;
            rays.push(Ray::new(eye, fwd + right * u + up * v));
        }
    }
    rays
}

/// 65536 rays from random points around the cube towards random points inside it.
fn random_rays() -> Vec<Ray> {
    let mut s = 0x1234_5678_9abc_def0u64;
    let mut f = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..65536)
        .map(|_| {
            let o = Vec3::new(f(), f(), f()) * 3.0 * N as f32 - Vec3::splat(N as f32);
            let t = Vec3::new(f(), f(), f()) * N as f32;
            Ray::new(o, t - o)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let oct = terrain();
    let skipped = oct.clone().with_skips();
    let mut g = c.benchmark_group("traversal");
    for (name, rays) in [("coherent", camera_rays()), ("random", random_rays())] {
        g.throughput(Throughput::Elements(rays.len() as u64));
        g.bench_with_input(BenchmarkId::new("fixed-point", name), &rays, |b, rays| {
            b.iter(|| rays.iter().filter(|r| oct.trace(black_box(r), Span::default()).is_some()).count())
        });
        g.bench_with_input(BenchmarkId::new("float", name), &rays, |b, rays| {
            b.iter(|| rays.iter().filter(|r| oct.trace_float(black_box(r), Span::default()).is_some()).count())
        });
        for (label, oct) in [("", &oct), ("+skips", &skipped)] {
            // The SIMD batch walk (the widest kernel this CPU has; SVORAY_SIMD=avx2|off for
            // less), in batches of 1024 rays like a renderer's tiles.
            g.bench_with_input(BenchmarkId::new(format!("batch{label}"), name), &rays, |b, rays| {
                b.iter(|| {
                    let mut hits = 0usize;
                    for chunk in rays.chunks(1024) {
                        oct.trace_batch_with(black_box(chunk), Span::default(), |_, _| hits += 1);
                    }
                    hits
                })
            });
        }
        g.bench_with_input(BenchmarkId::new("fixed-point+skips", name), &rays, |b, rays| {
            b.iter(|| rays.iter().filter(|r| skipped.trace(black_box(r), Span::default()).is_some()).count())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
