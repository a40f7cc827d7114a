//! A uniform grid over the ground plane that lists, per cell, the items overlapping it, and the
//! 2-D digital differential analyser (Amanatides & Woo) that walks a ray through its cells.

use super::street::Xz;
use super::texture::fast_floor;

/// A uniform grid of square cells over `(x, z)`, each listing item indices.
#[derive(Debug, Clone)]
pub(crate) struct Grid {
    origin: Xz,
    cell_m: f64,
    nx: usize,
    nz: usize,
    /// `starts[c]..starts[c + 1]` indexes `items` for cell `c` (row-major, `x` fastest).
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    /// Builds a grid covering `bounds = (min_x, min_z, max_x, max_z)` with cells of `cell_m`,
    /// where `overlaps(cell_bounds)` lists the items that touch each cell.
    pub fn build(
        bounds: [f64; 4],
        cell_m: f64,
        mut overlaps: impl FnMut([f64; 4]) -> Vec<u32>,
    ) -> Self {
        let nx = (((bounds[2] - bounds[0]) / cell_m).ceil() as usize).max(1);
        let nz = (((bounds[3] - bounds[1]) / cell_m).ceil() as usize).max(1);
        let mut starts = Vec::with_capacity(nx * nz + 1);
        let mut items = Vec::new();
        starts.push(0);
        for iz in 0..nz {
            for ix in 0..nx {
                let x0 = bounds[0] + ix as f64 * cell_m;
                let z0 = bounds[1] + iz as f64 * cell_m;
                items.extend(overlaps([x0, z0, x0 + cell_m, z0 + cell_m]));
                starts.push(items.len() as u32);
            }
        }
        Self {
            origin: [bounds[0], bounds[1]],
            cell_m,
            nx,
            nz,
            starts,
            items,
        }
    }

    /// The items of the cell containing `p`, or an empty list outside the grid.
    pub fn items_at(&self, p: Xz) -> &[u32] {
        match self.cell_of(p) {
            Some((ix, iz)) => self.cell_items(ix, iz),
            None => &[],
        }
    }

    fn cell_of(&self, p: Xz) -> Option<(usize, usize)> {
        let fx = fast_floor((p[0] - self.origin[0]) / self.cell_m) as f64;
        let fz = fast_floor((p[1] - self.origin[1]) / self.cell_m) as f64;
        if fx < 0.0 || fz < 0.0 || fx >= self.nx as f64 || fz >= self.nz as f64 {
            return None;
        }
        Some((fx as usize, fz as usize))
    }

    fn cell_items(&self, ix: usize, iz: usize) -> &[u32] {
        self.items_of(iz * self.nx + ix)
    }

    /// The items of cell number `cell` (row-major, `x` fastest).
    pub fn items_of(&self, cell: usize) -> &[u32] {
        &self.items[self.starts[cell] as usize..self.starts[cell + 1] as usize]
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.nx * self.nz
    }

    /// Walks the cells crossed by the ray `origin + t dir` (in `(x, z)`) for `t` in
    /// `[t_min, t_max]`, calling `visit(cell, t_cell_enter, t_cell_exit)` per cell in order;
    /// `visit` returns the new `t_max` (a hit shortens the walk). Stops when the walk passes
    /// `t_max`.
    pub fn walk(
        &self,
        origin: Xz,
        dir: Xz,
        t_min: f64,
        mut t_max: f64,
        mut visit: impl FnMut(usize, f64, f64) -> f64,
    ) {
        // Clip the ray to the grid's rectangle.
        let hi = [
            self.origin[0] + self.nx as f64 * self.cell_m,
            self.origin[1] + self.nz as f64 * self.cell_m,
        ];
        let mut t0 = t_min;
        let mut t1 = t_max;
        for a in 0..2 {
            if dir[a].abs() < 1e-15 {
                if origin[a] < self.origin[a] || origin[a] >= hi[a] {
                    return;
                }
            } else {
                let ta = (self.origin[a] - origin[a]) / dir[a];
                let tb = (hi[a] - origin[a]) / dir[a];
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
        }
        if t0 > t1 {
            return;
        }
        t_max = t1;
        let start = [origin[0] + dir[0] * t0, origin[1] + dir[1] * t0];
        let clamp_cell = |v: f64, n: usize| (fast_floor(v).max(0) as usize).min(n - 1);
        let mut cell = [
            clamp_cell((start[0] - self.origin[0]) / self.cell_m, self.nx),
            clamp_cell((start[1] - self.origin[1]) / self.cell_m, self.nz),
        ];
        let counts = [self.nx, self.nz];
        let mut step = [0_isize; 2];
        let mut t_next = [f64::INFINITY; 2];
        let mut t_delta = [f64::INFINITY; 2];
        for a in 0..2 {
            if dir[a] > 1e-15 {
                step[a] = 1;
                let boundary = self.origin[a] + (cell[a] + 1) as f64 * self.cell_m;
                t_next[a] = (boundary - origin[a]) / dir[a];
                t_delta[a] = self.cell_m / dir[a];
            } else if dir[a] < -1e-15 {
                step[a] = -1;
                let boundary = self.origin[a] + cell[a] as f64 * self.cell_m;
                t_next[a] = (boundary - origin[a]) / dir[a];
                t_delta[a] = -self.cell_m / dir[a];
            }
        }
        let mut t_enter = t0;
        loop {
            let axis = usize::from(t_next[1] < t_next[0]);
            let t_exit = t_next[axis];
            let index = cell[1] * self.nx + cell[0];
            t_max = visit(index, t_enter, t_exit.min(t_max)).min(t_max);
            t_enter = t_exit;
            if t_exit >= t_max {
                return;
            }
            let next = cell[axis] as isize + step[axis];
            if next < 0 || next as usize >= counts[axis] {
                return;
            }
            cell[axis] = next as usize;
            t_next[axis] += t_delta[axis];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid whose single item lives in the cell at x in [8, 10), z in [4, 6).
    fn grid() -> Grid {
        Grid::build([0.0, 0.0, 20.0, 20.0], 2.0, |b| {
            if b[0] == 8.0 && b[1] == 4.0 {
                vec![7]
            } else {
                vec![]
            }
        })
    }

    #[test]
    fn walk_visits_cells_in_order_and_finds_the_item() {
        let g = grid();
        let mut seen = Vec::new();
        let mut last_exit = 0.0;
        g.walk(
            [1.0, 1.0],
            [1.0, 0.5],
            0.0,
            100.0,
            |cell, t_enter, t_exit| {
                assert!(t_exit >= last_exit && t_enter <= t_exit);
                last_exit = t_exit;
                seen.extend_from_slice(g.items_of(cell));
                100.0
            },
        );
        assert_eq!(seen, vec![7]);
        assert_eq!(g.items_at([9.0, 5.0]), &[7]);
        assert!(g.items_at([-1.0, 5.0]).is_empty());
    }

    #[test]
    fn walk_stops_at_t_max() {
        let g = grid();
        let (mut cells, mut seen) = (Vec::new(), Vec::new());
        g.walk([1.0, 1.0], [1.0, 0.5], 0.0, 3.0, |cell, _, t_exit| {
            assert!(t_exit <= 3.0, "a cell past t_max: exit at {t_exit}");
            cells.push(cell);
            seen.extend_from_slice(g.items_of(cell));
            3.0
        });
        // From (1, 1) to (4, 2.5): cells (0, 0), (1, 0), (1, 1) of the 10-wide grid, and not
        // the item's cell (4, 2) further along the ray.
        assert_eq!(cells, vec![0, 1, 11]);
        assert!(seen.is_empty());
    }
}
