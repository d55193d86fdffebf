//! Triangle order for the post-transform vertex cache (Forsyth, "Linear-speed vertex cache
//! optimisation", 2006), then vertices renumbered in first-use order.
//!
//! Why it matters here: the polygon baseline must be a well-made polygon renderer. The convex
//! hull emits triangles in no useful order, and lavapipe's vertex stage (Mesa's draw module)
//! deduplicates vertices only within a small, index-hashed window, so a 724-vertex sphere was
//! shaded 1,735 times per instance. Triangles that reuse recent vertices, and vertex numbers
//! that grow with first use, keep that window (and any GPU's FIFO cache) hitting.

/// Cache size the scores assume (a common GPU post-transform cache; larger caches only help).
const CACHE_SIZE: usize = 32;

fn vertex_score(cache_position: Option<usize>, remaining: usize) -> f32 {
    if remaining == 0 {
        return -1.0;
    }
    let mut score = match cache_position {
        // The three vertices of the last triangle: a fixed score, so that the next triangle
        // does not simply reuse the same edge forever.
        Some(p) if p < 3 => 0.75,
        Some(p) if p < CACHE_SIZE => {
            let scale = 1.0 / (CACHE_SIZE - 3) as f32;
            (1.0 - (p - 3) as f32 * scale).powf(1.5)
        }
        _ => 0.0,
    };
    // Vertices with few triangles left are finished first (avoids leaving isolated ones).
    score += 2.0 * (remaining as f32).powf(-0.5);
    score
}

/// Reorders a triangle list (three indices per triangle, `vertex_count` vertices) for vertex
/// reuse and renumbers the vertices in first-use order. Returns the new indices and, for each
/// new vertex number, the old one. Winding is kept: each triangle's indices keep their cyclic
/// order.
pub fn optimize(indices: &[u32], vertex_count: usize) -> (Vec<u32>, Vec<u32>) {
    let tri_count = indices.len() / 3;
    // Triangles of each vertex.
    let mut remaining = vec![0usize; vertex_count];
    for &i in indices {
        remaining[i as usize] += 1;
    }
    let mut offsets = vec![0usize; vertex_count + 1];
    for v in 0..vertex_count {
        offsets[v + 1] = offsets[v] + remaining[v];
    }
    let mut fill = offsets.clone();
    let mut adjacency = vec![0usize; indices.len()];
    for (t, tri) in indices.chunks_exact(3).enumerate() {
        for &i in tri {
            adjacency[fill[i as usize]] = t;
            fill[i as usize] += 1;
        }
    }
    let mut cache_pos: Vec<Option<usize>> = vec![None; vertex_count];
    let mut score: Vec<f32> = (0..vertex_count)
        .map(|v| vertex_score(None, remaining[v]))
        .collect();
    let mut emitted = vec![false; tri_count];
    let tri_score = |t: usize, score: &[f32]| -> f32 {
        indices[3 * t..3 * t + 3]
            .iter()
            .map(|&i| score[i as usize])
            .sum()
    };
    let mut cache: Vec<u32> = Vec::with_capacity(CACHE_SIZE + 3);
    let mut order = Vec::with_capacity(tri_count);
    let mut next_unemitted = 0usize;
    while order.len() < tri_count {
        // The best triangle touching the cache, else the first one not yet emitted.
        let mut best: Option<(usize, f32)> = None;
        for &v in &cache {
            let v = v as usize;
            for &t in &adjacency[offsets[v]..offsets[v + 1]] {
                if !emitted[t] {
                    let s = tri_score(t, &score);
                    if !matches!(best, Some((_, b)) if s <= b) {
                        best = Some((t, s));
                    }
                }
            }
        }
        let t = match best {
            Some((t, _)) => t,
            None => {
                while emitted[next_unemitted] {
                    next_unemitted += 1;
                }
                next_unemitted
            }
        };
        emitted[t] = true;
        order.push(t);
        let tri = &indices[3 * t..3 * t + 3];
        for &i in tri {
            remaining[i as usize] -= 1;
        }
        // The triangle's vertices move to the front of the cache (LRU).
        let mut new_cache: Vec<u32> = tri.to_vec();
        new_cache.extend(cache.iter().copied().filter(|v| !tri.contains(v)));
        for &v in new_cache.iter().skip(CACHE_SIZE) {
            cache_pos[v as usize] = None;
        }
        new_cache.truncate(CACHE_SIZE);
        for (p, &v) in new_cache.iter().enumerate() {
            cache_pos[v as usize] = Some(p);
        }
        for &v in new_cache.iter().chain(tri.iter()) {
            score[v as usize] = vertex_score(cache_pos[v as usize], remaining[v as usize]);
        }
        cache = new_cache;
    }
    // Renumber vertices in first-use order.
    let mut new_of_old = vec![u32::MAX; vertex_count];
    let mut old_of_new = Vec::with_capacity(vertex_count);
    let mut out = Vec::with_capacity(indices.len());
    for t in order {
        for &i in &indices[3 * t..3 * t + 3] {
            if new_of_old[i as usize] == u32::MAX {
                new_of_old[i as usize] = old_of_new.len() as u32;
                old_of_new.push(i);
            }
            out.push(new_of_old[i as usize]);
        }
    }
    // Vertices no triangle uses keep a place at the end.
    for (old, n) in new_of_old.iter().enumerate() {
        if *n == u32::MAX {
            old_of_new.push(old as u32);
        }
    }
    (out, old_of_new)
}

/// Vertex shader runs per triangle for a FIFO post-transform cache of `size` entries (average
/// cache miss ratio, ACMR; 0.5 is the limit for large closed meshes).
pub fn acmr(indices: &[u32], size: usize) -> f64 {
    let mut fifo = std::collections::VecDeque::with_capacity(size);
    let mut misses = 0usize;
    for &i in indices {
        if !fifo.contains(&i) {
            misses += 1;
            if fifo.len() == size {
                fifo.pop_front();
            }
            fifo.push_back(i);
        }
    }
    misses as f64 / (indices.len() / 3).max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::repulsion_sphere;

    #[test]
    fn reordered_spheres_reuse_vertices_and_keep_their_triangles() {
        for n in [100usize, 724] {
            let sphere = repulsion_sphere(n, 1).unwrap();
            let (indices, old_of_new) = optimize(&sphere.indices, sphere.vertices.len());
            assert_eq!(indices.len(), sphere.indices.len());
            // The same triangles with the same winding, up to renumbering and rotation.
            let canon = |t: [u32; 3]| {
                let k = (0..3).min_by_key(|&k| t[k]).unwrap();
                [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
            };
            let mut before: Vec<[u32; 3]> = sphere
                .indices
                .chunks_exact(3)
                .map(|t| canon([t[0], t[1], t[2]]))
                .collect();
            let mut after: Vec<[u32; 3]> = indices
                .chunks_exact(3)
                .map(|t| {
                    canon([
                        old_of_new[t[0] as usize],
                        old_of_new[t[1] as usize],
                        old_of_new[t[2] as usize],
                    ])
                })
                .collect();
            before.sort_unstable();
            after.sort_unstable();
            assert_eq!(before, after);
            let (a0, a1) = (acmr(&sphere.indices, 32), acmr(&indices, 32));
            eprintln!("sphere {n}: ACMR (FIFO 32) {a0:.3} → {a1:.3}");
            assert!(a1 < 0.75, "n = {n}: ACMR {a1}");
            assert!(a1 < 0.6 * a0, "n = {n}: {a0} → {a1}");
        }
    }
}
