//! Volume fill of open meshes: consistent orientation without a closed
//! shell to probe, and the sampling grid classified by winding numbers.

use super::{consistent_shells, flip_shell, CellGrid, MeshShape, WINDING_CELLS_PER_AXIS};
use glam::DVec3;
use rayon::prelude::*;

/// Below this winding number at all eight corners, a cell free of triangles
/// is skipped by sampling. Well under ½: a harmonic function can rise
/// between corners, and a skipped cell only costs volume, never accuracy
/// (every drawn point is tested).
const SKIP_BELOW: f64 = 0.25;

/// Make each edge-connected shell's triangles agree with its first one, then
/// flip shells whose signed volume about their own centroid is negative: a
/// nearly closed shell (a head with eye holes) so faces outward, as the
/// winding number needs. A file's own consistent orientation is kept when
/// its shells enclose positive volume.
pub(super) fn orient_open(idx: &mut [[u32; 3]], pos: &[DVec3]) {
    for component in consistent_shells(idx) {
        let corners = || {
            component
                .iter()
                .map(|&t| idx[t as usize].map(|i| pos[i as usize]))
        };
        let centroid =
            corners().map(|[a, b, c]| a + b + c).sum::<DVec3>() / (3 * component.len()) as f64;
        let volume: f64 = corners()
            .map(|[a, b, c]| (a - centroid).dot((b - centroid).cross(c - centroid)))
            .sum();
        if volume < 0.0 {
            flip_shell(idx, &component);
        }
    }
}

impl MeshShape {
    /// The volume grid of an open mesh: cells a triangle's box touches, or
    /// with a corner whose winding number is [`SKIP_BELOW`] or more, are
    /// drawn and tested (2); the rest are skipped (0). No cell is accepted
    /// untested: `w ≥ ½` has no exact cell-wise answer.
    pub(super) fn build_winding_cells(&mut self) {
        let grid = CellGrid::over(&self.bounds, self.tol, WINDING_CELLS_PER_AXIS);
        let mut cells = self.surface_cells(&grid);
        let [nx, ny, nz] = grid.dims.map(|d| d + 1);
        // Each corner is a pure function of its position: parallel and
        // deterministic.
        let corner: Vec<bool> = (0..nx * ny * nz)
            .into_par_iter()
            .map(|i| {
                let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
                let p = grid.min + DVec3::new(x as f64, y as f64, z as f64) * grid.cell;
                self.winding_at(p) >= SKIP_BELOW
            })
            .collect();
        for (c, cell) in cells.iter_mut().enumerate() {
            if *cell == 2 {
                continue;
            }
            let (x, y, z) = grid.coords(c);
            let any = (0..8).any(|k| {
                let (dx, dy, dz) = (k & 1, (k >> 1) & 1, k >> 2);
                corner[((z + dz) * ny + y + dy) * nx + x + dx]
            });
            *cell = if any { 2 } else { 0 };
        }
        self.draw = (0..cells.len() as u32)
            .filter(|&i| cells[i as usize] != 0)
            .collect();
        self.cells = cells;
        self.dims = grid.dims;
        self.cell = grid.cell;
    }
}
