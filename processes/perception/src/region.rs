//! The search region R (paper IV-A, Fig. 2(d)): every crop pixel in the 3x3 window of an edge
//! pixel. Only these pixels get a feature vector.

/// Row-major crop indices of the pixels within one pixel of an edge (`edges[i] != 0`), in
/// ascending order, into `out`; `mark` is scratch.
pub fn edge_windows(
    edges: &[u8],
    width: usize,
    height: usize,
    mark: &mut Vec<bool>,
    out: &mut Vec<u32>,
) {
    mark.clear();
    mark.resize(edges.len(), false);
    for y in 0..height {
        for x in 0..width {
            if edges[y * width + x] == 0 {
                continue;
            }
            for yy in y.saturating_sub(1)..(y + 2).min(height) {
                for xx in x.saturating_sub(1)..(x + 2).min(width) {
                    mark[yy * width + xx] = true;
                }
            }
        }
    }
    out.clear();
    out.extend(
        mark.iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| i as u32),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_edge_pixel_gives_its_window_clipped_at_borders() {
        let mut e = vec![0u8; 5 * 4];
        e[5 + 2] = 255;
        e[0] = 255;
        let (mut m, mut r) = (vec![], vec![]);
        edge_windows(&e, 5, 4, &mut m, &mut r);
        assert_eq!(r, vec![0, 1, 2, 3, 5, 6, 7, 8, 11, 12, 13]);
    }
}
