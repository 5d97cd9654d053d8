// The packed octree's cells, split over CELL_BINDINGS storage bindings of 2^shift cells each,
// so that a scene may be larger than the device's largest storage binding: bind group 1, which
// the scene owns (crates/svo-gpu/src/scene.rs). A scene that fits one binding binds it at all
// four places, and its pipelines set CELLS_SPLIT to false: one load, no switch (which costs
// lavapipe a third of a frame). `cell_at(i)` is cell i of the whole array, as on the CPU.

override CELLS_SPLIT: bool = true;

struct CellLayout {
    // log2 of the cells per binding.
    shift: u32,
    // The number of cells.
    count: u32,
    pad0: u32,
    pad1: u32,
}

@group(1) @binding(0) var<uniform> cell_layout: CellLayout;
@group(1) @binding(1) var<storage, read> cells0: array<u32>;
@group(1) @binding(2) var<storage, read> cells1: array<u32>;
@group(1) @binding(3) var<storage, read> cells2: array<u32>;
@group(1) @binding(4) var<storage, read> cells3: array<u32>;

fn cell_at(i: u32) -> u32 {
    if !CELLS_SPLIT {
        return cells0[i];
    }
    let j = i & ((1u << cell_layout.shift) - 1u);
    switch i >> cell_layout.shift {
        case 0u: {
            return cells0[j];
        }
        case 1u: {
            return cells1[j];
        }
        case 2u: {
            return cells2[j];
        }
        default: {
            return cells3[j];
        }
    }
}
