use super::*;
use proptest::prelude::*;

/// [`components`] as first written, a cell at a time (the reference): each set cell
/// joined to its labelled neighbours to the left and above, the statistics summed in a
/// second raster pass.
fn cell_by_cell(mask: &[u8], edge: &[u8], w: usize, h: usize) -> (Vec<u32>, Vec<Component>) {
    let mut labels = vec![0u32; w * h];
    let mut parent = vec![0u32];
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if mask[i] == 0 {
                continue;
            }
            let mut neigh = Vec::new();
            if x > 0 && labels[i - 1] != 0 {
                neigh.push(labels[i - 1]);
            }
            if y > 0 {
                for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let l = labels[i - w - x + xx];
                    if l != 0 {
                        neigh.push(l);
                    }
                }
            }
            let roots: Vec<u32> = neigh.iter().map(|&l| find(&mut parent, l)).collect();
            let best = match roots.iter().min() {
                Some(&b) => b,
                None => {
                    parent.push(parent.len() as u32);
                    parent.len() as u32 - 1
                }
            };
            for r in roots {
                parent[r as usize] = best;
            }
            labels[i] = best;
        }
    }
    let mut root_to_comp = vec![u32::MAX; parent.len()];
    let mut comps: Vec<Component> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if labels[i] == 0 {
                continue;
            }
            let r = find(&mut parent, labels[i]) as usize;
            if root_to_comp[r] == u32::MAX {
                root_to_comp[r] = comps.len() as u32;
                comps.push(Component {
                    x0: x,
                    y0: y,
                    x1: x,
                    y1: y,
                    ..Component::default()
                });
            }
            let k = root_to_comp[r];
            labels[i] = k + 1;
            let c = &mut comps[k as usize];
            let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
            c.area += 1;
            c.sx += fx;
            c.sy += fy;
            c.sxx += fx * fx;
            c.syy += fy * fy;
            c.sxy += fx * fy;
            c.edge += edge[i] as u32;
            c.x0 = c.x0.min(x);
            c.x1 = c.x1.max(x);
            c.y0 = c.y0.min(y);
            c.y1 = c.y1.max(y);
        }
    }
    (labels, comps)
}

/// A mask of `w × h` cells from `seed`: random cells set with probability `density`
/// percent, plus a few filled discs (blobs as large as tires, with holes and
/// diagonal-only contacts from the random cells around them). Set cells carry the value
/// `set` (binarization writes 1; any non-zero value is set).
fn mask_of(w: usize, h: usize, density: u64, set: u8, seed: u64) -> Vec<u8> {
    let mut s = seed;
    let mut next = move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        s >> 33
    };
    let mut m: Vec<u8> = (0..w * h)
        .map(|_| if next() % 100 < density { set } else { 0 })
        .collect();
    for _ in 0..(next() % 4) {
        let (cx, cy, r) = (next() % w as u64, next() % h as u64, 1 + next() % 12);
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as i64 - cx as i64, y as i64 - cy as i64);
                if dx * dx + dy * dy <= (r * r) as i64 {
                    m[y * w + x] = set;
                }
            }
        }
    }
    m
}

fn check(mask: &[u8], w: usize, h: usize) -> std::result::Result<(), TestCaseError> {
    let mut edge = Vec::new();
    super::super::binary::edges(mask, w, h, &mut edge);
    let (want_labels, want) = cell_by_cell(mask, &edge, w, h);
    let (mut labels, mut parent) = (vec![7; 3], vec![9; 5]);
    let got = components(mask, &edge, w, h, &mut labels, &mut parent);
    prop_assert_eq!(got.len(), want.len());
    for (g, e) in got.iter().zip(&want) {
        prop_assert_eq!(g, e);
        // Bit for bit, not only equal as numbers.
        let bits = |c: &Component| [c.sx, c.sy, c.sxx, c.syy, c.sxy].map(f64::to_bits);
        prop_assert_eq!(bits(g), bits(e));
    }
    prop_assert_eq!(labels, want_labels);
    Ok(())
}

proptest! {
    #[test]
    fn runs_label_as_the_cell_by_cell_labelling(
        w in 1usize..70, h in 1usize..40, density in 0u64..80, set in 1u8..=255, seed in any::<u64>()
    ) {
        check(&mask_of(w, h, density, set, seed), w, h)?;
    }
}

#[test]
fn runs_label_shapes_that_join_late_and_touch_diagonally() {
    // A "U" whose arms join only in its last row, a staircase touching only at corners,
    // a comb whose teeth a bar joins below and which the right border's cells touch
    // diagonally, and a lone cell in the bottom left corner.
    let rows = [
        "#..#..#.........#",
        "#..#...#...#.#.#.",
        "#..#....#..#.#.#.",
        "####.....#.#####.",
        ".........#......#",
        "#...............#",
    ];
    let (w, h) = (rows[0].len(), rows.len());
    let mask: Vec<u8> = rows
        .iter()
        .flat_map(|r| r.bytes().map(|b| u8::from(b == b'#')))
        .collect();
    check(&mask, w, h).unwrap();
    let mut edge = Vec::new();
    super::super::binary::edges(&mask, w, h, &mut edge);
    let comps = components(&mask, &edge, w, h, &mut Vec::new(), &mut Vec::new());
    assert_eq!(comps.len(), 4, "{comps:?}");
    assert_eq!(
        comps.iter().map(|c| c.area).collect::<Vec<_>>(),
        [10, 5, 14, 1]
    );
    // Whole frames' masks: empty, full, and a checkerboard (every cell diagonal to the
    // next: one component).
    let (w, h) = (37, 23);
    check(&vec![0; w * h], w, h).unwrap();
    check(&vec![1; w * h], w, h).unwrap();
    let board: Vec<u8> = (0..w * h)
        .map(|i| u8::from((i % w + i / w) % 2 == 0))
        .collect();
    check(&board, w, h).unwrap();
    super::super::binary::edges(&board, w, h, &mut edge);
    let comps = components(&board, &edge, w, h, &mut Vec::new(), &mut Vec::new());
    assert_eq!(comps.len(), 1);
}

proptest! {
    /// [`erode`] is the cell-by-cell erosion as first written.
    #[test]
    fn erosion_is_the_cell_by_cell_erosion(
        w in 1usize..40, h in 1usize..30, density in 0u64..100, seed in any::<u64>()
    ) {
        let cells: Vec<bool> = mask_of(w, h, density, 1, seed).iter().map(|&v| v != 0).collect();
        let mut want = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                want[i] = cells[i]
                    && x > 0
                    && y > 0
                    && x + 1 < w
                    && y + 1 < h
                    && cells[i - 1]
                    && cells[i + 1]
                    && cells[i - w]
                    && cells[i + w];
            }
        }
        let mut got = vec![true; w * h];
        erode(&cells, &mut got, w, h);
        prop_assert_eq!(got, want);
    }
}
